"""A single robosuite RoboMimic task as a torchrl env.

Example:
    >>> from rapac_rl.envs.robomimic.env import RobomimicEnv
    >>> env = RobomimicEnv("can", seed=0)
    >>> td = env.rand_step(env.reset())
    >>> td["observation"].shape, td["next", "success"].item()
    (torch.Size([23]), False)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .absolute_actions import suite_action
from .suite import make_suite_env
from .tasks import TASK_SPECS


class RobomimicEnv(EnvBase):
    """``task`` ("can", "square", "transport") on robosuite 1.5 with Panda arms at 20 Hz.

    Outputs ``"observation"`` (robomimic's low-dim keys concatenated, float32), each key on
    its own (``"object"``, ``"robot0_eef_pos"``, ...), ``"success"`` (the task's own
    ``_check_success``), ``reward`` (robosuite's sparse reward), ``done``, ``terminated``
    (success, when ``terminate_on_success``) and ``truncated`` (``horizon`` steps done).
    With ``return_state`` it also outputs ``"sim_state"``, the flattened MuJoCo state as
    robomimic stores it; a reset tensordict that carries ``"sim_state"`` restores that
    state instead of sampling a new episode, so batched envs can replay recorded states.

    Args:
        task: one of :data:`rapac_rl.envs.robomimic.TASKS` (``<task>_abs``: absolute actions,
            :mod:`rapac_rl.envs.robomimic.absolute_actions`).
        seed: seeds robosuite's generator at construction (see ``set_seed`` for later).
        horizon: steps before truncation (default: the task's 400 / 400 / 700).
        terminate_on_success: end the episode at the first successful step.
        return_state: add ``"sim_state"`` to every output.
        **suite_overrides: extra ``robosuite.make`` arguments (e.g. ``reward_shaping``).

    ``suite_env`` is the robosuite env (privileged state for scripted experts),
    ``env_args`` robomimic's metadata for it.
    """

    def __init__(self, task: str, seed: int | None = None, horizon: int | None = None,
                 terminate_on_success: bool = True, return_state: bool = False,
                 **suite_overrides: Any):
        super().__init__(batch_size=torch.Size([]))
        self.task = task
        self.task_spec = TASK_SPECS[task]
        self.suite_env, self.env_args = make_suite_env(task, seed=seed, **suite_overrides)
        self.horizon = horizon or self.task_spec.horizon
        self.terminate_on_success = terminate_on_success
        self.return_state = return_state
        self._steps = 0
        self._make_specs()

    def _make_specs(self) -> None:
        def flag() -> Categorical:
            return Categorical(2, shape=(1,), dtype=torch.bool)

        obs = {key: Unbounded(shape=(size,), dtype=torch.float32)
               for key, size in self.task_spec.obs_keys}
        obs["observation"] = Unbounded(shape=(self.task_spec.obs_dim,), dtype=torch.float32)
        obs["success"] = flag()
        if self.return_state:
            obs["sim_state"] = Unbounded(shape=(self.get_sim_state().size,), dtype=torch.float64)
        self.observation_spec = Composite(obs)
        if self.task_spec.absolute:  # poses to reach, in the controllers' input frames
            self.action_spec = Unbounded(shape=(self.task_spec.action_dim,), dtype=torch.float32)
        else:
            self.action_spec = Bounded(-1.0, 1.0, shape=(self.task_spec.action_dim,),
                                       dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag())

    # -- MuJoCo state --------------------------------------------------------------------
    def get_sim_state(self) -> np.ndarray:
        """The flattened MuJoCo state (time, qpos, qvel), robomimic's ``states`` row."""
        return np.asarray(self.suite_env.sim.get_state().flatten())

    def set_sim_state(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """Restores a flattened state; returns robosuite's observation dict for it."""
        sim = self.suite_env.sim
        sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
        sim.forward()
        return self._fresh_observations()

    def _fresh_observations(self) -> dict[str, np.ndarray]:
        # Object-to-eef sensors read the robot sensors' cached values: refresh twice so that
        # they see this state's, not the previous one's (robosuite's first reset obs has
        # zeros there otherwise).
        self.suite_env._get_observations(force_update=True)
        return self.suite_env._get_observations(force_update=True)

    def low_dim(self, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """robomimic's low-dim keys from a robosuite observation dict (float32)."""
        return {key: np.asarray(raw["object-state" if key == "object" else key],
                                dtype=np.float32).reshape(size)
                for key, size in self.task_spec.obs_keys}

    def success(self) -> bool:
        """The task's own success check on the current sim state."""
        return bool(self.suite_env._check_success())

    # -- torchrl hooks -------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        fresh = np.random.default_rng(seed).bit_generator.state
        # robosuite's placement samplers hold this generator: reseed it in place.
        self.suite_env.rng.bit_generator.state = fresh

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "sim_state" in tensordict.keys():
            self.suite_env.reset()
            raw = self.set_sim_state(tensordict.get("sim_state").cpu().numpy())
        else:
            self.suite_env.reset()
            raw = self._fresh_observations()
        self._steps = 0
        false = torch.zeros(1, dtype=torch.bool)
        return self._output(raw, success=torch.tensor([self.success()]), done=false,
                            terminated=false.clone(), truncated=false.clone())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy().astype(np.float64)
        action = suite_action(action) if self.task_spec.absolute else np.clip(action, -1.0, 1.0)
        raw, reward, _, _ = self.suite_env.step(action)
        self._steps += 1
        success = self.success()
        terminated = success and self.terminate_on_success
        truncated = self._steps >= self.horizon and not terminated
        return self._output(
            raw, reward=torch.tensor([reward], dtype=torch.float32),
            success=torch.tensor([success]), done=torch.tensor([terminated or truncated]),
            terminated=torch.tensor([terminated]), truncated=torch.tensor([truncated]),
        )

    def _output(self, raw: dict[str, np.ndarray], **entries: torch.Tensor) -> TensorDict:
        obs = self.low_dim(raw)
        entries.update({key: torch.from_numpy(value) for key, value in obs.items()})
        entries["observation"] = torch.from_numpy(np.concatenate(list(obs.values())))
        if self.return_state:
            entries["sim_state"] = torch.from_numpy(self.get_sim_state())
        return TensorDict(entries, batch_size=self.batch_size)
