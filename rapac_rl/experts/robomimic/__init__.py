"""Scripted experts for RoboMimic's Can, Square and Transport (privileged sim state).

Each expert is a stage machine over the robosuite env inside a
:class:`~rapac_rl.envs.robomimic.RobomimicEnv`; :func:`run_episode` runs one episode,
``python -m rapac_rl.cli.robomimic_expert_eval`` measures success rates. See
``docs/robomimic.md``.

Example:
    >>> from rapac_rl.envs.robomimic import RobomimicEnv
    >>> env = RobomimicEnv("can", seed=0, terminate_on_success=False)
    >>> expert = make_expert(env)
    >>> type(expert).__name__
    'CanExpert'
"""

from __future__ import annotations

import importlib

EXPERTS = {"can": ".can:CanExpert", "square": ".square:SquareExpert",
           "transport": ".transport:TransportExpert"}


_LAZY = {"run_episode": ".episodes", "Episode": ".episodes", "StageMachine": ".machine"}


def __getattr__(name: str):
    """Imports torch-backed names on first use (keeps the CLIs' ``--help`` fast)."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name], __name__), name)


def make_expert(env):
    """The scripted expert (a :class:`StageMachine`) of ``env.task``."""
    module, name = EXPERTS[env.task].split(":")
    return getattr(importlib.import_module(module, __name__), name)(env)


__all__ = ["EXPERTS", "make_expert", "run_episode", "Episode", "StageMachine"]
