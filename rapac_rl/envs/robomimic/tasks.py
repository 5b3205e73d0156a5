"""The three RoboMimic tasks: robosuite environment, robots, horizon and low-dim keys.

Example:
    >>> from rapac_rl.envs.robomimic.tasks import TASK_SPECS
    >>> TASK_SPECS["transport"].obs_dim, TASK_SPECS["transport"].action_dim
    (59, 14)
"""

from __future__ import annotations

from dataclasses import dataclass

# robomimic's low-dim key sizes; "object" is robosuite's "object-state".
_ROBOT_KEYS = {"eef_pos": 3, "eef_quat": 4, "gripper_qpos": 2}


def _keys(object_dim: int, robots: int) -> tuple[tuple[str, int], ...]:
    keys = [("object", object_dim)]
    for r in range(robots):
        keys += [(f"robot{r}_{name}", size) for name, size in _ROBOT_KEYS.items()]
    return tuple(keys)


@dataclass(frozen=True)
class TaskSpec:
    """One task: ``env_name`` and ``robots`` go to ``robosuite.make``.

    ``obs_keys`` are (key, size) pairs in the order they are concatenated into
    ``"observation"``: robomimic's low-dim keys as Diffusion Policy's robomimic configs list
    them (``object`` first, then each robot's eef position, eef quaternion, gripper qpos).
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


TASK_SPECS: dict[str, TaskSpec] = {
    "can": TaskSpec("PickPlaceCan", ("Panda",), 400, _keys(14, 1)),
    "square": TaskSpec("NutAssemblySquare", ("Panda",), 400, _keys(14, 1)),
    "transport": TaskSpec("TwoArmTransport", ("Panda", "Panda"), 700, _keys(41, 2),
                          world_frame=True),
}
TASKS: tuple[str, ...] = tuple(TASK_SPECS)
