"""Experts that solve the Kinetix levels without delay: MPPI on copies of the simulator.

:class:`MPPIExpert` plans for the copies of a :class:`~rapac_rl.envs.kinetix.KinetixEnv`;
:func:`run_episode` runs one episode with it, delay-free or on stale states;
``python -m rapac_rl.cli.kinetix_expert_eval`` measures success rates. See docs/kinetix_experts.md.

Example:
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> from rapac_rl.experts import MPPIExpert, expert_config
    >>> env = make_kinetix_env("cartpole_thrust", seed=0)
    >>> expert = MPPIExpert(env, expert_config("cartpole_thrust", samples=16), seed=0)
"""

from __future__ import annotations

from .config import CostConfig, ExpertConfig, LEVEL_CONFIGS, PlannerConfig, expert_config

_LAZY = {"MPPIExpert": ".mppi", "run_episode": ".episodes", "Episode": ".episodes",
         "episode_seed": ".episodes"}


def __getattr__(name: str):
    """Imports the simulator-backed names on first use (keeps ``--help`` of the CLIs fast)."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(_LAZY[name], __name__), name)


__all__ = ["MPPIExpert", "ExpertConfig", "PlannerConfig", "CostConfig", "LEVEL_CONFIGS",
           "expert_config", "run_episode", "Episode", "episode_seed"]
