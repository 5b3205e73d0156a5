"""Absolute end-effector actions: the pose each arm's controller is to reach, as a policy learns it.

A ``<task>_abs`` env (:mod:`rapac_rl.envs.robomimic.tasks`) takes, per arm, ``(position 3,
rotation 6, gripper 1)``: the goal position and orientation of robosuite's OSC controller in
its input frame, the orientation as the first two columns of its rotation matrix (the layout
of :func:`rapac_rl.policies.normalizer.rotation_6d`, continuous where an axis-angle flips near
a half turn, as the arms' downward grip is), and the gripper command as in the delta task.
:func:`goal_actions` reads that action off the controllers after a delta step, which turns a
delta demonstration into an absolute one; :func:`suite_action` is the inverse map to
robosuite's ``(position, axis-angle, gripper)`` input.

Example:
    >>> import numpy as np
    >>> six = to_6d(np.eye(3))
    >>> six.tolist(), np.allclose(from_6d(2 * six), np.eye(3))
    ([1.0, 0.0, 0.0, 0.0, 1.0, 0.0], True)
    >>> suite_action(np.r_[0.1, 0.2, 0.3, six, -1.0]).tolist()
    [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, -1.0]
"""

from __future__ import annotations

import numpy as np

ARM_ACTION = 10
"""Entries of one arm's absolute action: position 3, rotation 6, gripper 1."""


def to_6d(matrix: np.ndarray) -> np.ndarray:
    """The first two columns ``[..., 6]`` of rotation matrices ``[..., 3, 3]``, column by column."""
    return np.swapaxes(matrix[..., :, :2], -1, -2).reshape(*matrix.shape[:-2], 6)


def from_6d(six: np.ndarray) -> np.ndarray:
    """The rotation matrices ``[..., 3, 3]`` nearest two columns ``[..., 6]`` (Gram-Schmidt)."""
    a, b = six[..., :3], six[..., 3:]
    x = a / np.linalg.norm(a, axis=-1, keepdims=True).clip(min=1e-8)
    b = b - (x * b).sum(-1, keepdims=True) * x
    y = b / np.linalg.norm(b, axis=-1, keepdims=True).clip(min=1e-8)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def suite_action(action: np.ndarray) -> np.ndarray:
    """robosuite's absolute input ``[7 * arms]`` (position, axis-angle, gripper) for ``action`` ``[10 * arms]``."""
    from scipy.spatial.transform import Rotation

    arms = np.asarray(action, dtype=np.float64).reshape(-1, ARM_ACTION)
    rotvec = Rotation.from_matrix(from_6d(arms[:, 3:9])).as_rotvec()
    return np.concatenate([arms[:, :3], rotvec, arms[:, 9:]], axis=1).reshape(-1)


def arm_controllers(suite_env) -> list:
    """The OSC controller of every arm of ``suite_env``, in the order of its action's arms."""
    return [robot.composite_controller.part_controllers[arm] for robot in suite_env.robots for arm in robot.arms]


def goal_actions(suite_env, delta_action: np.ndarray) -> np.ndarray:
    """The absolute action ``[10 * arms]`` that sets the goals ``suite_env``'s last step set from ``delta_action``.

    ``delta_action`` ``[7 * arms]`` is that step's action; its gripper commands carry over.
    """
    grippers = np.asarray(delta_action, dtype=np.float64).reshape(-1, 7)[:, 6:]
    arms = [np.concatenate([c.goal_pos, to_6d(c.goal_ori), g]) for c, g in zip(arm_controllers(suite_env), grippers)]
    return np.concatenate(arms)
