"""robomimic's low-dim datasets of Can, Square and Transport: robosuite env name and observation keys.

One table for both sides of the format: the HDF5 reader (:mod:`rapac_rl.data.robomimic_hdf5`)
picks a file's keys and task from its ``env_args``, and the robosuite env
(:mod:`rapac_rl.envs.robomimic.tasks`) builds ``"observation"`` from the same keys in the
same order: ``object`` (robosuite's object-state) first, then each robot's eef position,
eef quaternion and gripper qpos, as Diffusion Policy's robomimic configs list them.
``quaternions`` are where the (x, y, z, w) quaternions start in that observation (robosuite
1.5's object-state order), for policies that encode them sign-free.

Example:
    >>> LOW_DIM["transport"].obs_keys[:2], LOW_DIM["transport"].obs_dim
    ((('object', 41), ('robot0_eef_pos', 3)), 59)
    >>> task_of_env("PickPlaceCan")
    'can'
    >>> LOW_DIM["square"].quaternions
    (3, 10, 17)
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
    object_quaternions: tuple[int, ...]
    """Start indices of the quaternions within the object-state."""

    @property
    def obs_keys(self) -> tuple[tuple[str, int], ...]:
        """(key, size) pairs in the order they are concatenated into ``"observation"``."""
        arms = [(f"robot{r}_{name}", size) for r in range(self.robots) for name, size in ROBOT_KEYS]
        return (("object", self.object_dim), *arms)

    @property
    def obs_dim(self) -> int:
        return sum(size for _, size in self.obs_keys)

    @property
    def quaternions(self) -> tuple[int, ...]:
        """Start indices of every quaternion in ``"observation"``: the object-state's, then each arm's eef_quat."""
        arm = sum(size for _, size in ROBOT_KEYS)
        return (*self.object_quaternions, *(self.object_dim + r * arm + 3 for r in range(self.robots)))


LOW_DIM: dict[str, LowDimLayout] = {
    # object-state: the object's position and quaternion relative to the eef, then in the world
    "can": LowDimLayout("PickPlaceCan", robots=1, object_dim=14, object_quaternions=(3, 10)),
    "square": LowDimLayout("NutAssemblySquare", robots=1, object_dim=14, object_quaternions=(3, 10)),
    # object-state: payload, trash and lid-handle poses first, then positions and flags only
    "transport": LowDimLayout("TwoArmTransport", robots=2, object_dim=41, object_quaternions=(3, 10, 17)),
}


def task_of_env(env_name: str) -> str | None:
    """The task (``"can"``, ``"square"``, ``"transport"``) of a robosuite env name, or None."""
    return next((task for task, layout in LOW_DIM.items() if layout.env_name == env_name), None)


def absolute_task(task: str) -> str:
    """The name of ``task`` with absolute actions (``"square"`` -> ``"square_abs"``, robomimic's dataset suffix)."""
    return f"{task}_abs"


def task_of_env_args(env_args: dict) -> str | None:
    """The task of robomimic env metadata ``env_args``: :func:`task_of_env`'s, its :func:`absolute_task`
    where its arms' controllers take absolute inputs (``input_type="absolute"``)."""
    task = task_of_env(env_args.get("env_name", ""))
    parts = env_args.get("env_kwargs", {}).get("controller_configs", {}).get("body_parts", {})
    absolute = any(part.get("input_type") == "absolute" for part in parts.values())
    return None if task is None else absolute_task(task) if absolute else task


__all__ = ["LOW_DIM", "LowDimLayout", "ROBOT_KEYS", "absolute_task", "task_of_env", "task_of_env_args"]
