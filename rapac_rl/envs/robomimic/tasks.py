"""The three RoboMimic tasks: robosuite environment, robots, horizon and low-dim keys.

Example:
    >>> from rapac_rl.envs.robomimic.tasks import TASK_SPECS
    >>> TASK_SPECS["transport"].obs_dim, TASK_SPECS["transport"].action_dim
    (59, 14)
"""

from __future__ import annotations

from dataclasses import dataclass

from rapac_rl.data.robomimic_low_dim import LOW_DIM


@dataclass(frozen=True)
class TaskSpec:
    """One task: ``env_name`` and ``robots`` go to ``robosuite.make``.

    ``obs_keys`` are (key, size) pairs in the order they are concatenated into
    ``"observation"``: robomimic's low-dim keys of the task
    (:data:`rapac_rl.data.robomimic_low_dim.LOW_DIM`, which the HDF5 reader uses too).
    ``world_frame`` makes each arm's delta action world-framed (Transport).
    """

    env_name: str
    robots: tuple[str, ...]
    horizon: int
    obs_keys: tuple[tuple[str, int], ...]
    world_frame: bool = False

    @property
    def obs_dim(self) -> int:
        return sum(size for _, size in self.obs_keys)

    @property
    def action_dim(self) -> int:
        return 7 * len(self.robots)


def _spec(task: str, horizon: int, world_frame: bool = False) -> TaskSpec:
    layout = LOW_DIM[task]
    return TaskSpec(layout.env_name, ("Panda",) * layout.robots, horizon, layout.obs_keys, world_frame)


TASK_SPECS: dict[str, TaskSpec] = {
    "can": _spec("can", 400),
    "square": _spec("square", 400),
    "transport": _spec("transport", 700, world_frame=True),
}
TASKS: tuple[str, ...] = tuple(TASK_SPECS)
