"""Environment factories: ``make_env("<family>/<task>")`` returns a torchrl env.

Families are imported lazily so that listing or building one family never pays for the
simulators of another (robosuite, pymunk); a family whose optional extra is not installed
says which one to install (``pip install 'rapac-rl[kinetix]'``). Importing this package
registers the Kinetix levels with gymnasium (``gym.make("rapac_rl/Kinetix-<level>-v0")``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from rapac_rl.envs.kinetix import register_gym_envs

if TYPE_CHECKING:
    from torchrl.envs import EnvBase

# family -> (module, factory name, task-list name)
_FAMILIES: dict[str, tuple[str, str, str]] = {
    "gym": ("rapac_rl.envs.gym_tasks", "make_gym_env", "GYM_TASKS"),
    "kinetix": ("rapac_rl.envs.kinetix", "make_kinetix_env", "LEVELS"),
    "robomimic": ("rapac_rl.envs.robomimic", "make_robomimic_env", "TASKS"),
}


def _family(name: str) -> tuple[str, object]:
    family, sep, task = name.partition("/")
    if not sep or not task or family not in _FAMILIES:
        raise ValueError(
            f"unknown environment {name!r}: expected '<family>/<task>' with family in "
            f"{sorted(_FAMILIES)}; see rapac_rl.envs.list_envs()"
        )
    return task, importlib.import_module(_FAMILIES[family][0])


def make_env(name: str, num_envs: int = 1, seed: int | None = None, **kwargs) -> "EnvBase":
    """Builds the torchrl env ``name`` (e.g. ``"kinetix/cartpole_thrust"``) with ``num_envs`` copies."""
    task, module = _family(name)
    factory = getattr(module, _FAMILIES[name.partition("/")[0]][1])
    return factory(task, num_envs=num_envs, seed=seed, **kwargs)


def list_envs() -> list[str]:
    """Every environment name ``make_env`` accepts."""
    names = []
    for family, (module_name, _, tasks_attr) in _FAMILIES.items():
        module = importlib.import_module(module_name)
        names += [f"{family}/{task}" for task in getattr(module, tasks_attr)]
    return names


register_gym_envs()

__all__ = ["make_env", "list_envs"]
