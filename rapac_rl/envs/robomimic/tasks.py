"""The three RoboMimic tasks: robosuite environment, robots, horizon and low-dim keys.

Each task also comes with absolute actions, ``<task>_abs`` (robomimic's ``*_abs`` datasets,
Diffusion Policy's ``abs_action``): the arms' controllers take the end-effector pose to reach
instead of a step towards it (:mod:`rapac_rl.envs.robomimic.absolute_actions`).

Example:
    >>> from rapac_rl.envs.robomimic.tasks import TASK_SPECS
    >>> TASK_SPECS["transport"].obs_dim, TASK_SPECS["transport"].action_dim
    (59, 14)
    >>> TASK_SPECS["square_abs"].action_dim, TASK_SPECS["square_abs"].delta_task
    (10, 'square')
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from rapac_rl.data.robomimic_low_dim import LOW_DIM, absolute_task

from .absolute_actions import ARM_ACTION


@dataclass(frozen=True)
class TaskSpec:
    """One task: ``env_name`` and ``robots`` go to ``robosuite.make``.

    ``obs_keys`` are (key, size) pairs in the order they are concatenated into
    ``"observation"``: robomimic's low-dim keys of the task
    (:data:`rapac_rl.data.robomimic_low_dim.LOW_DIM`, which the HDF5 reader uses too).
    ``world_frame`` makes each arm's action world-framed (Transport). ``absolute``: each arm
    takes ``(position 3, rotation 6, gripper 1)`` of the pose to reach, not a 7-entry delta.
    ``delta_task`` is the task with the same env and delta actions: its
    :data:`~rapac_rl.data.robomimic_low_dim.LOW_DIM` entry, and the one the scripted experts and
    their action records act in.
    """

    env_name: str
    robots: tuple[str, ...]
    horizon: int
    obs_keys: tuple[tuple[str, int], ...]
    world_frame: bool = False
    absolute: bool = False
    delta_task: str = ""

    @property
    def obs_dim(self) -> int:
        return sum(size for _, size in self.obs_keys)

    @property
    def action_dim(self) -> int:
        return (ARM_ACTION if self.absolute else 7) * len(self.robots)


def _spec(task: str, horizon: int, world_frame: bool = False) -> TaskSpec:
    layout = LOW_DIM[task]
    return TaskSpec(layout.env_name, ("Panda",) * layout.robots, horizon, layout.obs_keys, world_frame,
                    delta_task=task)


_DELTA: dict[str, TaskSpec] = {
    "can": _spec("can", 400),
    "square": _spec("square", 400),
    "transport": _spec("transport", 700, world_frame=True),
}
TASK_SPECS: dict[str, TaskSpec] = {
    **_DELTA,
    **{absolute_task(task): dataclasses.replace(spec, absolute=True) for task, spec in _DELTA.items()},
}
TASKS: tuple[str, ...] = tuple(TASK_SPECS)
