"""The natively batched torchrl env of one Kinetix level.

Example:
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> env = make_kinetix_env("cartpole_thrust", num_envs=4, seed=0)
    >>> rollout = env.rollout(10)
    >>> rollout["next", "observation"].shape
    torch.Size([4, 10, 108])
    >>> sorted(k for k in rollout["next"].keys() if k in ("done", "success", "terminated"))
    ['done', 'success', 'terminated']
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from rapac_rl.profiles import KINETIX

from .batch import SceneBatch, body_poses
from .observation import CLIP, EntityObservation
from .render import render_scene
from .scene import Role

ACTION_DIM = 6  # entries 0..3 drive motor bindings, 4..5 thruster bindings
MAX_STEPS = 256
ACTION_NOISE = KINETIX.action_noise  # std of the N(0, sigma^2) noise added to every executed action
DENSE_SCALE = 1.0 / (6.0 * MAX_STEPS)  # per-step shaping: -distance(green, blue) * this


_ACTION_LOW = np.array([-1.0, -1.0, -1.0, -1.0, 0.0, 0.0])


class ControlStep(NamedTuple):
    """One control step of every copy, as numpy arrays ``[N, ...]``."""

    observation: np.ndarray  #: float32 [N, O]
    applied_action: np.ndarray  #: float32 [N, 6]: the action after noise and clipping
    reward: np.ndarray  #: float64 [N]
    terminated: np.ndarray  #: bool [N]: green touched red or blue
    truncated: np.ndarray  #: bool [N]: the step limit was reached first
    success: np.ndarray  #: bool [N]: green touched blue


def execute_action(action: np.ndarray) -> np.ndarray:
    """Clips a raw action [..., 6] in place: motor entries to [-1, 1], thrusters to [0, 1]."""
    return np.minimum(np.maximum(action, _ACTION_LOW, out=action), 1.0, out=action)


class KinetixEnv(EnvBase):
    """``num_envs`` pymunk copies of a Kinetix level, stepped together in one process.

    One control step is 2 physics steps of 1/60 s. The episode ends on the first control
    step where the green body touches red (reward -1, failure) or blue (+1, success), or
    after ``max_steps`` steps (truncated).

    Args:
        level: one of :data:`rapac_rl.envs.kinetix.LEVELS`.
        num_envs: number of copies (the env's batch size).
        action_noise: std of the Gaussian noise added to every executed action before
            clipping (RTC's benchmark uses 0.1); 0 disables it. Seed it with ``set_seed``.
        dense_reward: add ``-distance(green, blue) / 6 / 256`` to every step's reward
            that does not end in success (the shaping RTC's experts trained with).
        max_steps: episode length limit in control steps.
        seed: seeds the action noise.
        device: where the output tensors live (the physics runs on the CPU).

    Output keys: ``"observation"`` (float32 [*B, 12 * num_bodies], see
    :mod:`~.observation`), ``"applied_action"`` (float32 [*B, 6], what the physics
    executed: the action after noise and clipping), ``"success"`` (bool [*B, 1]) and
    ``"reward"``, ``"done"``, ``"terminated"``, ``"truncated"``.

    The physical state of every copy is available for planners as arrays: see
    :meth:`get_physics_state` and :meth:`set_physics_state`.
    """

    def __init__(
        self,
        level: str,
        num_envs: int = 1,
        *,
        action_noise: float = ACTION_NOISE,
        dense_reward: bool = False,
        max_steps: int = MAX_STEPS,
        seed: int | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.level = level
        self.sim = SceneBatch(level, num_envs)
        self.action_noise = float(action_noise)
        self.dense_reward = dense_reward
        self.max_steps = max_steps
        self.observe = EntityObservation(self.sim.plan)
        self._green = self.sim.scene.role_indices(Role.GREEN)[0]
        self._blue = self.sim.scene.role_indices(Role.BLUE)[0]
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._rng = np.random.default_rng(seed)
        self._make_specs(num_envs)

    def _make_specs(self, n: int) -> None:
        def flag() -> Categorical:
            return Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device)

        self.observation_spec = Composite(
            observation=Bounded(-CLIP, CLIP, shape=(n, self.observe.size), dtype=torch.float32,
                                device=self.device),
            applied_action=Bounded(-1.0, 1.0, shape=(n, ACTION_DIM), dtype=torch.float32,
                                   device=self.device),
            success=flag(),
            shape=(n,), device=self.device,
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, ACTION_DIM), dtype=torch.float32,
                                   device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(),
                                   shape=(n,), device=self.device)

    # -- torchrl hooks -------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        ids = None if mask is None else np.flatnonzero(mask.reshape(-1).cpu().numpy())
        n = self.batch_size[0]
        false = torch.zeros(n, 1, dtype=torch.bool)
        return self._output(
            observation=self.reset_copies(ids),
            applied_action=np.zeros((n, ACTION_DIM), dtype=np.float32),
            success=false, done=false, terminated=false.clone(), truncated=false.clone(),
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.step_copies(tensordict.get("action").detach().cpu().numpy(), self._rng)

        def flags(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(x).reshape(-1, 1)

        return self._output(
            observation=out.observation,
            applied_action=out.applied_action,
            reward=torch.from_numpy(out.reward.astype(np.float32)).reshape(-1, 1),
            success=flags(out.success), done=flags(out.terminated | out.truncated),
            terminated=flags(out.terminated), truncated=flags(out.truncated),
        )

    # -- the control step on arrays (this env's hooks and the gymnasium view share it) ----
    def reset_copies(self, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """Restarts the chosen copies (all by default); returns every copy's observation [N, O]."""
        ids = np.arange(self.batch_size[0]) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        self._restart(ids)
        self._steps[ids] = 0
        return self.observe(self._physical_state())

    def step_copies(self, action: np.ndarray, noise_generator: np.random.Generator) -> ControlStep:
        """One control step of every copy with ``action`` [N, 6]: noise from ``noise_generator``, clipping, physics, reward."""
        action = np.array(action, dtype=np.float64).reshape(self.batch_size[0], ACTION_DIM)
        if self.action_noise:
            action += noise_generator.normal(0.0, self.action_noise, size=action.shape)
        execute_action(action)
        reward = self._advance(action)
        self._steps += 1
        state = self._physical_state()
        terminated = reward != 0.0
        success = reward > 0.0
        truncated = (self._steps >= self.max_steps) & ~terminated
        if self.dense_reward:
            reward = reward - np.where(success, 0.0, self._distance(state) * DENSE_SCALE)
        return ControlStep(self.observe(state), action.astype(np.float32), reward, terminated, truncated, success)

    # the simulator behind the control step (the reference env swaps in the original Kinetix)
    def _restart(self, env_ids: np.ndarray) -> None:
        self.sim.reset(env_ids)

    def _advance(self, action: np.ndarray) -> np.ndarray:
        """One control step under the executed ``action`` [N, 6]; returns the sparse reward [N]."""
        return self.sim.step(action)

    def _physical_state(self) -> np.ndarray:
        return self.sim.get_state()

    def _output(self, observation: np.ndarray, applied_action: np.ndarray, **entries) -> TensorDict:
        entries["observation"] = torch.from_numpy(observation)
        entries["applied_action"] = torch.from_numpy(applied_action)
        out = TensorDict(entries, batch_size=self.batch_size)
        return out if self.device is None or self.device.type == "cpu" else out.to(self.device)

    def _distance(self, state: np.ndarray) -> np.ndarray:
        position = body_poses(self.sim.plan, state)["position"]
        return np.linalg.norm(position[:, self._green] - position[:, self._blue], axis=-1)

    # -- physics state for planners ------------------------------------------------------
    def get_physics_state(self, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """Full physical state of the chosen copies (all by default).

        Returns a float64 array [len(env_ids) or N, D, 6]: for each of the level's D
        dynamic rigid bodies (``env.sim.plan.dynamic_members`` lists the scene bodies in
        each), ``(x, y, angle, vx, vy, angular_velocity)`` of its centre of mass. Static
        bodies never move and are not part of it. The episode step counters are not
        included (see :meth:`set_physics_state`).
        """
        return self.sim.get_state(env_ids)

    def set_physics_state(self, state: np.ndarray, env_ids: Sequence[int] | None = None,
                          steps: np.ndarray | int | None = None) -> None:
        """Writes a state from :meth:`get_physics_state` into the chosen copies.

        ``steps``, if given, sets those copies' episode step counters (for truncation).
        Contact warm-starting caches are kept, which restores trajectories to ~1e-5 m
        (a reset, by contrast, restarts the copy as a freshly built space).
        """
        self.sim.set_state(state, env_ids)
        if steps is not None:
            ids = slice(None) if env_ids is None else np.asarray(env_ids)
            self._steps[ids] = steps

    @property
    def step_counts(self) -> np.ndarray:
        """Control steps taken since each copy's last reset, [N] int64."""
        return self._steps.copy()

    def render(self, index: int = 0, size: int = 200) -> np.ndarray:
        """RGB image [size, size, 3] (uint8) of copy ``index`` in its current state."""
        return render_scene(self.sim.plan, self.sim.get_state([index])[0], size=size)
