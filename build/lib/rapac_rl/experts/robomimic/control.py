"""Pose servoing for robosuite's delta OSC_POSE arms, in the world frame.

An action's position part moves the OSC goal by up to 5 cm and its rotation part (axis-angle)
by up to 0.5 rad from the achieved pose, so ``(target - current) / scale``, clipped to
[-1, 1], servoes the gripper site (the frame the OSC tracks) onto a target pose.

Example:
    >>> import numpy as np
    >>> from rapac_rl.experts.robomimic.control import top_down, arm_action
    >>> R = top_down(0.0)
    >>> arm_action(np.zeros(3), R, np.array([0.1, 0, 0]), R, grip=-1.0).round(3).tolist()
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

POS_SCALE = 0.05  # metres per unit action
ROT_SCALE = 0.5   # radians per unit action
OPEN, CLOSE = -1.0, 1.0


def top_down(yaw: float) -> np.ndarray:
    """Gripper-site rotation pointing down with the fingers closing along world ``yaw``.

    The site's x axis is the fingers' closing axis and its z axis the approach direction.
    """
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def wrap(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def yaw_of(rotation: np.ndarray) -> float:
    """Heading of a rotation's x axis in the world's xy plane."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def arm_action(pos: np.ndarray, rot: np.ndarray, target_pos: np.ndarray,
               target_rot: np.ndarray, grip: float, gain: float = 1.0) -> np.ndarray:
    """The 7-d action that moves the site at (``pos``, ``rot``) toward the target pose."""
    dpos = gain * (np.asarray(target_pos) - pos) / POS_SCALE
    drot = Rotation.from_matrix(target_rot @ rot.T).as_rotvec() / ROT_SCALE
    return np.concatenate([np.clip(dpos, -1, 1), np.clip(drot, -1, 1), [grip]])


class Arm:
    """Reads one robot's gripper-site pose and wrist joint from a robosuite env."""

    def __init__(self, suite_env, index: int = 0):
        self.env = suite_env
        robot = suite_env.robots[index]
        self.site = robot.eef_site_id["right"]
        self.wrist_qpos = robot._ref_joint_pos_indexes[-1]
        self.wrist_axis_id = suite_env.sim.model.joint_name2id(robot.robot_joints[-1])

    @property
    def pos(self) -> np.ndarray:
        return np.array(self.env.sim.data.site_xpos[self.site])

    @property
    def rot(self) -> np.ndarray:
        return np.array(self.env.sim.data.site_xmat[self.site]).reshape(3, 3)

    @property
    def wrist(self) -> float:
        """Joint 7's angle."""
        return float(self.env.sim.data.qpos[self.wrist_qpos])

    @property
    def wrist_sign(self) -> float:
        """+1 if turning the wrist joint positively turns the gripper about world +z."""
        return float(np.sign(self.env.sim.data.xaxis[self.wrist_axis_id][2]))

    def to(self, target_pos: np.ndarray, target_rot: np.ndarray, grip: float,
           gain: float = 1.0) -> np.ndarray:
        """Action toward a target pose."""
        return arm_action(self.pos, self.rot, target_pos, target_rot, grip, gain)
