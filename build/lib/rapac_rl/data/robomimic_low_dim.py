"""robomimic's low-dim datasets of Can, Square and Transport: robosuite env name and observation keys.

One table for both sides of the format: the HDF5 reader (:mod:`rapac_rl.data.robomimic_hdf5`)
picks a file's keys and task from its ``env_args``, and the robosuite env
(:mod:`rapac_rl.envs.robomimic.tasks`) builds ``"observation"`` from the same keys in the
same order: ``object`` (robosuite's object-state) first, then each robot's eef position,
eef quaternion and gripper qpos, as Diffusion Policy's robomimic configs list them.

Example:
    >>> LOW_DIM["transport"].obs_keys[:2], LOW_DIM["transport"].obs_dim
    ((('object', 41), ('robot0_eef_pos', 3)), 59)
    >>> task_of_env("PickPlaceCan")
    'can'
"""

from __future__ import annotations

from dataclasses import dataclass

#: robomimic's low-dim keys of each robot arm and their sizes
ROBOT_KEYS = (("eef_pos", 3), ("eef_quat", 4), ("gripper_qpos", 2))


@dataclass(frozen=True)
class LowDimLayout:
    """The low-dim observation of one task: ``object_dim`` object-state entries, then ``robots`` arms' keys."""

    env_name: str
    robots: int
    object_dim: int

    @property
    def obs_keys(self) -> tuple[tuple[str, int], ...]:
        """(key, size) pairs in the order they are concatenated into ``"observation"``."""
        arms = [(f"robot{r}_{name}", size) for r in range(self.robots) for name, size in ROBOT_KEYS]
        return (("object", self.object_dim), *arms)

    @property
    def obs_dim(self) -> int:
        return sum(size for _, size in self.obs_keys)


LOW_DIM: dict[str, LowDimLayout] = {
    "can": LowDimLayout("PickPlaceCan", robots=1, object_dim=14),
    "square": LowDimLayout("NutAssemblySquare", robots=1, object_dim=14),
    "transport": LowDimLayout("TwoArmTransport", robots=2, object_dim=41),
}


def task_of_env(env_name: str) -> str | None:
    """The task (``"can"``, ``"square"``, ``"transport"``) of a robosuite env name, or None."""
    return next((task for task, layout in LOW_DIM.items() if layout.env_name == env_name), None)


__all__ = ["LOW_DIM", "LowDimLayout", "ROBOT_KEYS", "task_of_env"]
