"""Scripted Square expert: put the square nut around the square peg.

Stages: settle (the nut spawns above the table) -> approach (above the handle, fingers
across it) -> descend -> close -> lift (nut centre to z = 1.0, above the 0.95 peg top) ->
turn (the wrist, once, to the multiple of 90 degrees of the nut's yaw that keeps the
handle from pointing +x, out of reach, and wrist joint 7 within +-2.7 rad) -> servo (the
nut centre, not the gripper, over the peg, correcting the yaw) -> descend onto the peg
(only while centred) -> release (once the nut is below z = 0.86) -> retreat. The task's
check already fires while the handle is held, so the demo only ends after the release. A
nut that leaves the fingers sends the machine back to settle.

Example:
    >>> from rapac_rl.envs.robomimic import RobomimicEnv
    >>> env = RobomimicEnv("square", seed=0, terminate_on_success=False)
    >>> _ = env.reset()
    >>> SquareExpert(env).act().shape
    (7,)
"""

from __future__ import annotations

import numpy as np

from .control import CLOSE, OPEN, Arm, top_down, wrap, yaw_of
from .machine import StageMachine

CARRY_Z, RELEASE_Z = 1.0, 0.86
# Grasp point on the handle, in the nut frame: the handle box spans x in (0.029, 0.079),
# the ring's wall ends at 0.044; 5 mm above the handle's centre keeps the tips off the table.
GRASP = np.array([0.062, 0.0, 0.005])
WRIST_LIMIT = 2.7
QUARTER = np.pi / 2


def quarter_error(yaw: float) -> float:
    """Distance of ``yaw`` from the nearest multiple of 90 degrees, in [-45, 45) degrees."""
    return float((yaw + QUARTER / 2) % QUARTER - QUARTER / 2)


class SquareExpert(StageMachine):
    """Privileged-state nut assembly for ``NutAssemblySquare``."""

    first = "settle"

    def reset(self) -> None:
        super().reset()
        suite = self.env.suite_env
        self.arm = Arm(suite)
        self.nut_body = suite.obj_body_id["SquareNut"]
        self.peg = np.array(suite.sim.data.body_xpos[suite.peg1_body_id])
        self.rot = top_down(yaw_of(self.arm.rot))
        self.target_yaw = 0.0

    # -- privileged state ----------------------------------------------------------------
    @property
    def nut(self) -> np.ndarray:
        return np.array(self.env.suite_env.sim.data.body_xpos[self.nut_body])

    @property
    def nut_yaw(self) -> float:
        return yaw_of(np.array(self.env.suite_env.sim.data.body_xmat[self.nut_body]).reshape(3, 3))

    @property
    def handle(self) -> np.ndarray:
        """The grasp point on the handle."""
        data = self.env.suite_env.sim.data
        return data.body_xpos[self.nut_body] + data.body_xmat[self.nut_body].reshape(3, 3) @ GRASP

    def held(self) -> bool:
        return bool(np.linalg.norm(self.handle - self.arm.pos) < 0.03)

    def yaw_error(self) -> float:
        """The nut's yaw minus the chosen square yaw."""
        return wrap(self.nut_yaw - self.target_yaw)

    # -- stages --------------------------------------------------------------------------
    def stage_settle(self) -> np.ndarray:
        if self.ticks >= 5:
            # fingers close across the handle, which runs along the nut's x axis
            yaw = self.nut_yaw + QUARTER
            current = yaw_of(self.arm.rot)
            yaw = min((yaw, yaw + np.pi), key=lambda y: abs(wrap(y - current)))
            self.rot = top_down(yaw)
            self.goto("approach")
        return self.arm.to(self.arm.pos + [0, 0, 0.01], self.rot, OPEN)

    def stage_approach(self) -> np.ndarray:
        target = self.handle + [0.0, 0.0, 0.08]
        error = target - self.arm.pos
        if np.linalg.norm(error[:2]) < 0.005 and abs(error[2]) < 0.02:
            self.goto("descend")
        return self.arm.to(target, self.rot, OPEN)

    def stage_descend(self) -> np.ndarray:
        target = self.handle
        error = target - self.arm.pos
        if np.linalg.norm(error[:2]) < 0.006 and abs(error[2]) < 0.01:
            self.goto("close")
        return self.arm.to(target, self.rot, OPEN)

    def stage_close(self) -> np.ndarray:
        if self.ticks >= 10:
            self.goto("lift")
        return self.arm.to(self.handle, self.rot, CLOSE)

    def stage_lift(self) -> np.ndarray:
        target = self.arm.pos + [0.0, 0.0, CARRY_Z - self.nut[2]]
        if abs(CARRY_Z - self.nut[2]) < 0.02:
            self._choose_turn()
            self.goto("turn")
        return self._holding(target, self.rot)

    def _choose_turn(self) -> None:
        """Picks the gripper yaw that squares the nut, once, within reach and joint limits."""
        nut_yaw, grip_yaw = self.nut_yaw, yaw_of(self.arm.rot)
        options = []
        for k in range(4):  # the handle heads along k * 90 degrees once turned
            turn = wrap(k * QUARTER - nut_yaw)
            wrist = self.arm.wrist + self.arm.wrist_sign * turn
            if np.cos(k * QUARTER) < 0.5 and abs(wrist) < WRIST_LIMIT:
                options.append(turn)
        turn = min(options, key=abs) if options else -quarter_error(nut_yaw)
        self.target_yaw = wrap(nut_yaw + turn)
        self.rot = top_down(grip_yaw + turn)

    def stage_turn(self) -> np.ndarray:
        target = self.arm.pos + [0.0, 0.0, CARRY_Z - self.nut[2]]
        if abs(self.yaw_error()) < 0.05 or self.ticks > 40:
            self.goto("servo")
        return self._holding(target, self.rot)

    def _over_peg(self, z: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Gripper target putting the nut centre over the peg at height ``z``, its rotation
        with the nut's residual yaw corrected, and the nut's xy distance to the peg."""
        offset = np.r_[self.peg[:2] - self.nut[:2], z - self.nut[2]]
        rot = top_down(yaw_of(self.arm.rot) - self.yaw_error())
        return self.arm.pos + offset, rot, float(np.linalg.norm(offset[:2]))

    def stage_servo(self) -> np.ndarray:
        target, rot, distance = self._over_peg(CARRY_Z)
        if distance < 0.003 and abs(self.yaw_error()) < 0.03:
            self.goto("lower")
        return self._holding(target, rot)

    def stage_lower(self) -> np.ndarray:
        _, _, distance = self._over_peg(self.nut[2])
        z = self.nut[2] - 0.02 if distance < 0.004 else self.nut[2]
        target, rot, _ = self._over_peg(z)
        if self.nut[2] < RELEASE_Z:
            self.goto("release")
        return self._holding(target, rot)

    def _holding(self, target: np.ndarray, rot: np.ndarray) -> np.ndarray:
        if not self.held():
            self.goto("settle")
        return self.arm.to(target, rot, CLOSE)

    def stage_release(self) -> np.ndarray:
        if self.ticks >= 10:
            self.goto("retreat")
        return self.arm.to(self.arm.pos, self.arm.rot, OPEN)

    def stage_retreat(self) -> np.ndarray:
        if self.env.success() and self.ticks >= 5:
            self.done = True
        return self.arm.to(self.arm.pos + [0.0, 0.0, 0.02], self.arm.rot, OPEN)
