"""The 12 Kinetix levels of the RTC benchmark, re-created with pymunk.

Scenes ship with the package (``scenes/<level>.json``); :func:`make_kinetix_env` builds
a natively batched torchrl env (``rapac_rl.envs.make_env("kinetix/<level>")`` calls it),
:func:`register_gym_envs` registers single gymnasium envs (``import rapac_rl.envs`` calls
it). The simulator is pymunk, the optional extra ``[kinetix]``. See ``docs/kinetix.md``.

Example:
    >>> from rapac_rl.envs import make_env
    >>> env = make_env("kinetix/h17_unicycle", num_envs=8, seed=0)
    >>> td = env.rand_step(env.reset())
    >>> td["next", "success"].shape
    torch.Size([8, 1])
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from rapac_rl.extras import extra_required

if TYPE_CHECKING:
    from .env import KinetixEnv

#: Public name -> the submodule defining it, imported on first use so that the package's
#: command-line tools answer ``--help`` without loading pymunk and torch.
_LAZY = {
    "SceneBatch": ".batch", "ScenePlan": ".builder", "build_space": ".builder", "plan_scene": ".builder",
    "KinetixEnv": ".env", "KinetixGymEnv": ".gym_env",
    "FEATURES": ".observation", "EntityObservation": ".observation", "render_scene": ".render",
    "Role": ".scene", "Scene": ".scene", "load_scene": ".scene",
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    with extra_required("kinetix"):
        return getattr(importlib.import_module(_LAZY[name], __name__), name)


LEVELS = (
    "grasp_easy", "catapult", "cartpole_thrust", "hard_lunar_lander", "mjc_half_cheetah",
    "mjc_swimmer", "mjc_walker", "h17_unicycle", "chain_lander", "catcher_v3", "trampoline",
    "car_launch",
)


def make_kinetix_env(level: str, num_envs: int = 1, seed: int | None = None,
                     **kwargs) -> KinetixEnv:
    """Builds the torchrl env of ``level`` with ``num_envs`` copies.

    Keyword arguments go to :class:`KinetixEnv` (``action_noise``, ``dense_reward``,
    ``max_steps``, ``device``).
    """
    if level not in LEVELS:
        raise ValueError(f"unknown Kinetix level {level!r}; expected one of {LEVELS}")
    with extra_required("kinetix"):
        from .env import KinetixEnv

    env = KinetixEnv(level, num_envs=num_envs, **kwargs)
    if seed is not None:
        env.set_seed(seed)
    return env


#: gymnasium id of a level; ``gym.make(GYM_ID.format(level=...))`` after ``import rapac_rl.envs``
GYM_ID = "rapac_rl/Kinetix-{level}-v0"


def register_gym_envs() -> list[str]:
    """Registers every level with gymnasium as ``rapac_rl/Kinetix-<level>-v0`` (once); returns the ids.

    The entry point is a string, so registering imports neither pymunk nor the env.

    Example:
        >>> len(register_gym_envs()), register_gym_envs()[2]
        (12, 'rapac_rl/Kinetix-cartpole_thrust-v0')
    """
    import gymnasium as gym

    ids = [GYM_ID.format(level=level) for level in LEVELS]
    for env_id, level in zip(ids, LEVELS):
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=f"{__name__}.gym_env:KinetixGymEnv", kwargs={"level": level})
    return ids


__all__ = [
    "LEVELS", "GYM_ID", "make_kinetix_env", "KinetixEnv", "KinetixGymEnv", "register_gym_envs",
    "SceneBatch", "ScenePlan", "Scene", "Role", "plan_scene", "build_space", "load_scene",
    "render_scene", "EntityObservation", "FEATURES",
]
