"""Scripted Transport expert: two Panda arms move the hammer from the start bin to the
target bin while the trash goes from the target bin to the trash bin.

Robot 0 (at y = -0.81) lifts the start bin's lid and sets it on the table, grasps the
hammer's handle 7 cm from its centre of mass toward the handle's end (the hammer spawns
along +-y, head either way), draws the head off the bin's walls, lifts it, passes a
relaxed waypoint, turns the hammer's head toward robot 1 (+y, choosing the way that keeps
its wrist joint in range) and holds it at the hand-over pose (gripper at (0, -0.05,
1.0)). Robot 1 (at y = +0.81) meanwhile moves the trash cube to the trash bin, then
waits; once the hammer is presented it grasps the handle beside the head, 10 cm further
along, robot 0 opens, rises off the handle and backs off, and robot 1 lowers the hammer
into the target bin and releases it. Every move between places travels at z >= 1.05 so
the arms clear the bins' walls; a grasped object that leaves the fingers sends that arm
back to its approach. The arms synchronise through three flags: hammer presented, hammer
taken, hammer released. Actions are world-frame deltas for both arms (the env's
convention).

Example:
    >>> from rapac_rl.envs.robomimic import RobomimicEnv
    >>> env = RobomimicEnv("transport", seed=0, terminate_on_success=False)
    >>> _ = env.reset()
    >>> TransportExpert(env).act().shape
    (14,)
"""

from __future__ import annotations

import numpy as np

from .control import CLOSE, OPEN, Arm, top_down, wrap, yaw_of
from .machine import StageMachine

SAFE_Z = 1.05
LID_DROP = np.array([-0.2, -0.45, 0.90])
HANDOVER = np.array([0.0, -0.05, 1.0])   # robot 0's gripper at the hand-over
WAYPOINT = np.array([0.05, -0.35, SAFE_Z])  # robot 0 relaxes its posture here first
# grasps along the hammer's axis (local z: handle -0.1 to +0.1, head to +0.135, centre of
# mass at +0.059): robot 1 beside the head, robot 0 10 cm toward the handle's end (closer,
# the arms' wrist links collide at the hand-over). A grasp farther from the centre of mass
# lets the hammer turn in the fingers.
GRASP1 = 0.085
GRASP0 = GRASP1 - 0.10
WRIST_LIMIT = 2.7  # joint 7 kept within this (its limit is 2.9 rad)
CLOSE_TICKS = 10
HAMMER_MIDDLE = 0.0175  # middle of the hammer's extent
HEAD = 0.1175  # centre of the head
FREE_SHIFT = 0.02  # the head drawn this far toward the start bin's centre before the lift


def via(pos: np.ndarray, target: np.ndarray, tol: float = 0.02) -> np.ndarray:
    """``target`` reached over the top: at ``SAFE_Z`` until above it in xy."""
    if np.linalg.norm(target[:2] - pos[:2]) > tol:
        return np.r_[target[:2], max(SAFE_Z, target[2])]
    return target


def across(heading: float, current_yaw: float) -> float:
    """Gripper yaw closing across an object whose axis heads along ``heading``."""
    options = (heading + np.pi / 2, heading - np.pi / 2)
    return min(options, key=lambda y: abs(wrap(y - current_yaw)))


class _ArmScript(StageMachine):
    """One arm's stages; ``team`` holds the scene state and the shared flags."""

    def __init__(self, team: "TransportExpert", index: int):
        self.team, self.arm = team, Arm(team.env.suite_env, index)
        super().__init__(team.env)

    def reset(self) -> None:
        super().reset()
        self.rot = top_down(yaw_of(self.arm.rot))
        self.hold = self.arm.pos
        self.grip = np.zeros(3)  # the fingers in the hammer's frame, once grasped

    def reached(self, target: np.ndarray, xy: float = 0.006, z: float = 0.01,
                patience: int = 25) -> bool:
        """At ``target``, or close to it after ``patience`` steps (the arm can settle short)."""
        error = target - self.arm.pos
        near = np.linalg.norm(error[:2]) < xy and abs(error[2]) < z
        return bool(near or (self.ticks > patience and np.linalg.norm(error) < 0.02))

    def move(self, target: np.ndarray, grip: float, next_stage: str | None = None,
             tol: float = 0.015, held: bool = True, regrasp: str | None = None) -> np.ndarray:
        """Travels over the top to ``target``; ``next_stage`` once there."""
        if not held and regrasp:
            self.goto(regrasp)
        elif next_stage and np.linalg.norm(target - self.arm.pos) < tol:
            self.goto(next_stage)
        return self.arm.to(via(self.arm.pos, target), self.rot, grip)

    def grasp(self, point: np.ndarray, next_stage: str) -> np.ndarray:
        """Closes at ``point``, frozen on the first step (fingers that touch first would
        otherwise push the object and the target with it)."""
        if self.ticks == 0:
            self.hold = point
        if self.ticks >= CLOSE_TICKS:
            self.goto(next_stage)
        return self.arm.to(self.hold, self.rot, CLOSE)

    def release(self, next_stage: str) -> np.ndarray:
        if self.ticks >= CLOSE_TICKS:
            self.goto(next_stage)
        return self.arm.to(self.hold, self.rot, OPEN)

    def near(self, point: np.ndarray) -> bool:
        return bool(np.linalg.norm(point - self.arm.pos) < 0.035)

    def grasp_hammer(self, along: float, next_stage: str) -> np.ndarray:
        """Closes on the hammer's axis at ``along``; where the fingers end up (they can
        slide along the handle while closing) is kept in the hammer's frame."""
        action = self.grasp(self.team.hammer_point(along), next_stage)
        if self.stage == next_stage:
            self.grip = self.team.to_hammer(self.arm.pos)
        return action

    def holds_hammer(self) -> bool:
        """The hammer has not left the fingers since :meth:`grasp_hammer`."""
        return bool(np.linalg.norm(self.team.from_hammer(self.grip) - self.arm.pos) < 0.03)


class _Robot0(_ArmScript):
    """Lid off, hammer up, hammer presented at the hand-over, released."""

    first = "lid_approach"

    def stage_lid_approach(self) -> np.ndarray:
        handle = self.team.lid_handle
        self.rot = top_down(across(np.pi / 2, yaw_of(self.arm.rot)))  # the handle runs along y
        target = handle + [0, 0, 0.08]
        if self.reached(target, z=0.02):
            self.goto("lid_descend")
        return self.arm.to(via(self.arm.pos, target), self.rot, OPEN)

    def stage_lid_descend(self) -> np.ndarray:
        target = self.team.lid_handle + [0, 0, 0.005]
        if self.reached(target):
            self.goto("lid_close")
        return self.arm.to(target, self.rot, OPEN)

    def stage_lid_close(self) -> np.ndarray:
        return self.grasp(self.team.lid_handle + [0, 0, 0.005], "lid_lift")

    def stage_lid_lift(self) -> np.ndarray:
        target = np.r_[self.hold[:2], SAFE_Z + 0.07]
        return self.move(target, CLOSE, "lid_carry", tol=0.02,
                         held=self.near(self.team.lid_handle), regrasp="lid_approach")

    def stage_lid_carry(self) -> np.ndarray:
        target = np.r_[LID_DROP[:2], SAFE_Z + 0.07]
        return self.move(target, CLOSE, "lid_lower", tol=0.02,
                         held=self.near(self.team.lid_handle), regrasp="lid_approach")

    def stage_lid_lower(self) -> np.ndarray:
        self.hold = LID_DROP
        return self.move(LID_DROP, CLOSE, "lid_release", tol=0.015,
                         held=self.near(self.team.lid_handle), regrasp="lid_approach")

    def stage_lid_release(self) -> np.ndarray:
        return self.release("hammer_approach")

    def stage_hammer_approach(self) -> np.ndarray:
        team = self.team
        # near yaw pi, the arm's rest yaw, from which it reaches the hand-over
        self.rot = top_down(across(team.hammer_heading, np.pi))
        target = team.hammer_point(GRASP0) + [0, 0, 0.08]
        if self.reached(target, z=0.02):
            self.goto("hammer_descend")
        return self.arm.to(via(self.arm.pos, target), self.rot, OPEN)

    def stage_hammer_descend(self) -> np.ndarray:
        # the site at the axis: the pads (4 mm above it) cover the handle's middle and the
        # fingertips stay 7 mm above the bin's floor
        target = self.team.hammer_point(GRASP0)
        if self.reached(target, z=0.005):
            self.goto("hammer_close")
        return self.arm.to(target, self.rot, OPEN)

    def stage_hammer_close(self) -> np.ndarray:
        return self.grasp_hammer(GRASP0, "hammer_free")

    def stage_hammer_free(self) -> np.ndarray:
        """Draws the head (whose face and claw stick out sideways) off the bin's walls: a
        head rubbing a wall on the way up turns the hammer in the fingers."""
        team = self.team
        if self.ticks == 0:
            away = team.start_bin[:2] - team.hammer_point(HEAD)[:2]
            self.hold = self.arm.pos + np.r_[FREE_SHIFT * away / np.linalg.norm(away), 0.01]
        if not self.holds_hammer():
            self.goto("hammer_approach")
        elif self.reached(self.hold, xy=0.004, z=0.004, patience=10):
            self.goto("hammer_lift")
        return self.arm.to(self.hold, self.rot, CLOSE)

    def stage_hammer_lift(self) -> np.ndarray:
        target = np.r_[self.hold[:2], SAFE_Z]
        return self.move(target, CLOSE, "present_via", tol=0.02, held=self.holds_hammer(),
                         regrasp="hammer_approach")

    def stage_present_via(self) -> np.ndarray:
        return self.move(WAYPOINT, CLOSE, "present", tol=0.03, held=self.holds_hammer(),
                         regrasp="hammer_approach")

    def _choose_turn(self, turn: float) -> float:
        """The way (+-1) to turn the wrist by ``turn`` or its complement, once: the
        shorter one that keeps joint 7 within ``WRIST_LIMIT``."""
        options = (turn, turn - 2 * np.pi * np.sign(turn))
        wrist = [abs(self.arm.wrist + self.arm.wrist_sign * t) for t in options]
        feasible = [t for t, w in zip(options, wrist) if w < WRIST_LIMIT]
        best = min(feasible, key=abs) if feasible else options[int(np.argmin(wrist))]
        return float(np.sign(best))

    def stage_present(self) -> np.ndarray:
        """Turns the hammer's head toward robot 1 (+y) on the way to the hand-over."""
        team = self.team
        turn = wrap(np.pi / 2 - team.hammer_heading)
        if self.ticks == 0:
            self.turn_sign = self._choose_turn(turn)
        if abs(turn) > np.pi / 2:
            turn = self.turn_sign * abs(turn)  # far from square: keep the chosen way
        self.rot = top_down(yaw_of(self.arm.rot) + np.clip(turn, -0.4, 0.4))
        if not self.holds_hammer():
            team.presented = False  # dropped: robot 1 goes back to waiting
            self.goto("hammer_approach")
        elif np.linalg.norm(HANDOVER - self.arm.pos) < 0.01 and abs(turn) < 0.05:
            team.presented = True
        self.hold = HANDOVER
        return self.arm.to(HANDOVER, self.rot, CLOSE)

    def stage_handoff(self) -> np.ndarray:
        if self.ticks >= CLOSE_TICKS:
            self.goto("clear")
        return self.arm.to(self.hold, self.rot, OPEN)

    def stage_clear(self) -> np.ndarray:
        """Open fingers rise off the handle before backing away (backing off at once can
        drag the hammer along by the handle)."""
        target = self.hold + [0, 0, 0.05]
        if self.reached(target, z=0.02) or self.ticks > 20:
            self.team.released = True
            self.goto("retreat")
        return self.arm.to(target, self.rot, OPEN)

    def stage_retreat(self) -> np.ndarray:
        return self.arm.to(np.array([0.0, -0.35, 1.1]), self.rot, OPEN)

    def act(self) -> np.ndarray:
        if self.stage == "present" and self.team.taken:
            self.goto("handoff")
        return super().act()


class _Robot1(_ArmScript):
    """Trash to the trash bin, hammer taken at the hand-over and dropped in the target bin."""

    first = "trash_approach"

    def stage_trash_approach(self) -> np.ndarray:
        team = self.team
        self.rot = top_down(across(team.trash_yaw, yaw_of(self.arm.rot)))
        target = team.trash + [0, 0, 0.08]
        if self.reached(target, z=0.02):
            self.goto("trash_descend")
        return self.arm.to(via(self.arm.pos, target), self.rot, OPEN)

    def stage_trash_descend(self) -> np.ndarray:
        target = self.team.trash + [0, 0, 0.005]
        if self.reached(target):
            self.goto("trash_close")
        return self.arm.to(target, self.rot, OPEN)

    def stage_trash_close(self) -> np.ndarray:
        return self.grasp(self.team.trash + [0, 0, 0.005], "trash_lift")

    def stage_trash_lift(self) -> np.ndarray:
        return self.move(np.r_[self.hold[:2], SAFE_Z], CLOSE, "trash_carry", tol=0.02,
                         held=self.near(self.team.trash), regrasp="trash_approach")

    def stage_trash_carry(self) -> np.ndarray:
        target = np.r_[self.team.trash_bin[:2], 1.0]
        self.hold = target
        return self.move(target, CLOSE, "trash_release", tol=0.015,
                         held=self.near(self.team.trash), regrasp="trash_approach")

    def stage_trash_release(self) -> np.ndarray:
        return self.release("wait")

    def stage_wait(self) -> np.ndarray:
        self.rot = top_down(across(np.pi / 2, yaw_of(self.arm.rot)))
        if self.team.presented:
            self.goto("take_approach")
        return self.arm.to(via(self.arm.pos, np.array([0.0, 0.2, SAFE_Z])), self.rot, OPEN)

    def stage_take_approach(self) -> np.ndarray:
        team = self.team
        if not team.presented:
            self.goto("wait")
        self.rot = top_down(across(team.hammer_heading, yaw_of(self.arm.rot)))
        target = team.hammer_point(GRASP1) + [0, 0, 0.06]
        if self.reached(target, z=0.02):
            self.goto("take_descend")
        return self.arm.to(target, self.rot, OPEN)

    def stage_take_descend(self) -> np.ndarray:
        target = self.team.hammer_point(GRASP1)
        if self.reached(target, z=0.005):
            self.goto("take_close")
        return self.arm.to(target, self.rot, OPEN)

    def stage_take_close(self) -> np.ndarray:
        action = self.grasp_hammer(GRASP1, "take_wait")
        if self.stage == "take_wait":
            self.team.taken = True
        return action

    def stage_take_wait(self) -> np.ndarray:
        if self.team.released and self.ticks >= 3:
            self.goto("hammer_lift")
        return self.arm.to(self.hold, self.rot, CLOSE)

    def _hammer_target(self, z: float) -> np.ndarray:
        """Gripper position putting the hammer's middle over the target bin at ``z``."""
        team = self.team
        offset = team.from_hammer(self.grip) - team.hammer_point(HAMMER_MIDDLE)
        return np.r_[team.target_bin[:2] + offset[:2], z]

    def stage_hammer_lift(self) -> np.ndarray:
        return self.move(np.r_[self.hold[:2], SAFE_Z + 0.05], CLOSE, "hammer_carry",
                         tol=0.02, held=self.holds_hammer(), regrasp="lost")

    def stage_hammer_carry(self) -> np.ndarray:
        return self.move(self._hammer_target(SAFE_Z + 0.05), CLOSE, "hammer_lower",
                         tol=0.015, held=self.holds_hammer(), regrasp="lost")

    def stage_hammer_lower(self) -> np.ndarray:
        target = self._hammer_target(0.93)
        self.hold = target
        return self.move(target, CLOSE, "hammer_release", tol=0.015,
                         held=self.holds_hammer(), regrasp="lost")

    def stage_hammer_release(self) -> np.ndarray:
        return self.release("retreat")

    def stage_retreat(self) -> np.ndarray:
        if self.ticks >= 5 and self.env.success():
            self.done = True
        return self.arm.to(np.r_[self.hold[:2], 1.1], self.rot, OPEN)

    def stage_lost(self) -> np.ndarray:
        """The hammer fell after the hand-over: nothing scripted recovers it."""
        return self.arm.to(self.arm.pos, self.rot, OPEN)


class TransportExpert(StageMachine):
    """Privileged-state two-arm script for ``TwoArmTransport`` (14-d world-frame action)."""

    def reset(self) -> None:
        suite = self.env.suite_env
        body = suite.sim.model.body_name2id
        self.bodies = {name: body(full) for name, full in [
            ("payload", "payload_root"), ("lid", "transport_start_bin_lid_root"),
            ("start_bin", "transport_start_bin_root"),
            ("trash", "trash_main"), ("target_bin", "transport_target_bin_root"),
            ("trash_bin", "transport_trash_bin_root")]}
        self.presented = self.taken = self.released = False
        self.robots = (_Robot0(self, 0), _Robot1(self, 1))
        self.done = False
        self.ticks = 0

    # -- scene ---------------------------------------------------------------------------
    def _pos(self, name: str) -> np.ndarray:
        return np.array(self.env.suite_env.sim.data.body_xpos[self.bodies[name]])

    def _rot(self, name: str) -> np.ndarray:
        return np.array(self.env.suite_env.sim.data.body_xmat[self.bodies[name]]).reshape(3, 3)

    @property
    def lid_handle(self) -> np.ndarray:
        return self._pos("lid") + self._rot("lid") @ [0.0, 0.0, 0.005]

    @property
    def trash(self) -> np.ndarray:
        return self._pos("trash")

    @property
    def trash_yaw(self) -> float:
        return yaw_of(self._rot("trash"))

    @property
    def start_bin(self) -> np.ndarray:
        return self._pos("start_bin")

    @property
    def trash_bin(self) -> np.ndarray:
        return self._pos("trash_bin")

    @property
    def target_bin(self) -> np.ndarray:
        return self._pos("target_bin")

    @property
    def hammer_heading(self) -> float:
        """Heading of the hammer's axis (handle end to head) in the xy plane."""
        axis = self._rot("payload")[:, 2]
        return float(np.arctan2(axis[1], axis[0]))

    def hammer_point(self, along: float) -> np.ndarray:
        """The point ``along`` metres up the hammer's axis from its centre."""
        return self._pos("payload") + self._rot("payload")[:, 2] * along

    def to_hammer(self, point: np.ndarray) -> np.ndarray:
        """A world point in the hammer's frame."""
        return self._rot("payload").T @ (point - self._pos("payload"))

    def from_hammer(self, local: np.ndarray) -> np.ndarray:
        """A point in the hammer's frame in the world."""
        return self._pos("payload") + self._rot("payload") @ local

    # -- stage machine -------------------------------------------------------------------
    @property
    def stage(self) -> str:
        return "|".join(r.stage for r in self.robots)

    @property
    def visited(self) -> list[str]:
        return [f"r0:{s}" for s in self.robots[0].visited] + [f"r1:{s}" for s in self.robots[1].visited]

    def act(self) -> np.ndarray:
        action = np.concatenate([r.act() for r in self.robots])
        self.done = self.robots[1].done
        self.ticks += 1
        return action
