"""The Kinetix levels as single gymnasium envs (numpy in, numpy out): a view of one-copy :class:`~.env.KinetixEnv`.

``import rapac_rl.envs`` registers every level as ``rapac_rl/Kinetix-<level>-v0``
(:func:`rapac_rl.envs.kinetix.register_gym_envs`); ``gym.make("rapac_rl.envs:<id>")``
imports it on the way.

Example:
    >>> import gymnasium as gym
    >>> import rapac_rl.envs
    >>> env = gym.make("rapac_rl/Kinetix-cartpole_thrust-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (108,)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rapac_rl.extras import extra_required

with extra_required("kinetix"):  # gym.make imports this module: say which extra brings pymunk
    from .env import ACTION_DIM, ACTION_NOISE, MAX_STEPS, KinetixEnv
    from .observation import CLIP


class KinetixGymEnv(gym.Env):
    """One copy of a Kinetix level, stepped by the same code as :class:`~.env.KinetixEnv`.

    The action noise comes from gymnasium's ``np_random`` (seeded by ``reset(seed=...)``),
    which draws what ``KinetixEnv.set_seed`` with the same seed draws, so both envs give
    the same trajectory for the same seed and actions. ``info`` carries ``"success"`` and
    ``"applied_action"`` (the action after noise and clipping). Arguments as for
    :class:`~.env.KinetixEnv`.

    Example:
        >>> env = KinetixGymEnv("h17_unicycle")
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        >>> info["applied_action"].shape, terminated or truncated
        ((6,), False)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, level: str, action_noise: float = ACTION_NOISE, dense_reward: bool = False,
                 max_steps: int = MAX_STEPS, render_mode: str | None = None) -> None:
        self.kinetix = KinetixEnv(level, num_envs=1, action_noise=action_noise, dense_reward=dense_reward,
                                  max_steps=max_steps)
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-CLIP, CLIP, (self.kinetix.observe.size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return self.kinetix.reset_copies()[0], {"success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        out = self.kinetix.step_copies(np.asarray(action)[None], self.np_random)
        info = {"success": bool(out.success[0]), "applied_action": out.applied_action[0]}
        return out.observation[0], float(out.reward[0]), bool(out.terminated[0]), bool(out.truncated[0]), info

    def render(self) -> np.ndarray:
        return self.kinetix.render(0)
