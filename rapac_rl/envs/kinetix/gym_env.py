"""The Kinetix levels as single gymnasium envs (numpy in, numpy out).

Example:
    >>> import gymnasium as gym
    >>> from rapac_rl.envs.kinetix import register_gym_envs
    >>> len(register_gym_envs())
    12
    >>> env = gym.make("rapac_rl/Kinetix-cartpole_thrust-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (108,)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .batch import SceneBatch, body_poses
from .env import ACTION_DIM, ACTION_NOISE, DENSE_SCALE, MAX_STEPS, execute_action
from .observation import CLIP, EntityObservation
from .render import render_scene
from .scene import Role

GYM_ID = "rapac_rl/Kinetix-{level}-v0"


class KinetixGymEnv(gym.Env):
    """One copy of a Kinetix level; same physics, reward and observation as the torchrl env.

    ``info`` carries ``"success"`` and ``"applied_action"`` (the action after noise and
    clipping). Arguments as for :class:`~.env.KinetixEnv`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, level: str, action_noise: float = ACTION_NOISE, dense_reward: bool = False,
                 max_steps: int = MAX_STEPS, render_mode: str | None = None) -> None:
        self.sim = SceneBatch(level, 1)
        self.observe = EntityObservation(self.sim.plan)
        self.action_noise = action_noise
        self.dense_reward = dense_reward
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-CLIP, CLIP, (self.observe.size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._green = self.sim.scene.role_indices(Role.GREEN)[0]
        self._blue = self.sim.scene.role_indices(Role.BLUE)[0]
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sim.reset()
        self._steps = 0
        return self.observe(self.sim.get_state())[0], {"success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.array(action, dtype=np.float64).reshape(1, ACTION_DIM)
        if self.action_noise:
            action += self.np_random.normal(0.0, self.action_noise, size=action.shape)
        execute_action(action)
        reward = float(self.sim.step(action)[0])
        self._steps += 1
        state = self.sim.get_state()
        terminated, success = reward != 0.0, reward > 0.0
        truncated = self._steps >= self.max_steps and not terminated
        if self.dense_reward and not success:
            position = body_poses(self.sim.plan, state)["position"][0]
            gap = position[self._green] - position[self._blue]
            reward -= float(np.linalg.norm(gap)) * DENSE_SCALE
        info = {"success": success, "applied_action": action[0].astype(np.float32)}
        return self.observe(state)[0], reward, terminated, truncated, info

    def render(self) -> np.ndarray:
        return render_scene(self.sim.plan, self.sim.get_state()[0])


def register_gym_envs() -> list[str]:
    """Registers every level as ``rapac_rl/Kinetix-<level>-v0``; returns the ids."""
    from . import LEVELS

    ids = []
    for level in LEVELS:
        env_id = GYM_ID.format(level=level)
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=KinetixGymEnv, kwargs={"level": level})
        ids.append(env_id)
    return ids
