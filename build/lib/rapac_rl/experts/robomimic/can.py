"""Scripted Can expert: pick the can from bin 1 and drop it into the target bin.

Stages: approach (10 cm above the can) -> descend (to its centre) -> close -> lift
(z = 1.0) -> carry -> lower (z = 0.93) -> release -> retreat; a can that slips out of the
fingers sends the machine back to approach. The target bin's nominal centre is out of
reach at carry height, so the can is dropped near (0.15, 0.34), inside the region the
task's check accepts (x in (0.10, 0.295), y in (0.28, 0.525)).

Example:
    >>> from rapac_rl.envs.robomimic import RobomimicEnv
    >>> env = RobomimicEnv("can", seed=0, terminate_on_success=False)
    >>> _ = env.reset()
    >>> expert = CanExpert(env)
    >>> expert.act().shape
    (7,)
"""

from __future__ import annotations

import numpy as np

from .control import CLOSE, OPEN, Arm, top_down, yaw_of
from .machine import StageMachine

DROP_XY = np.array([0.15, 0.34])
CARRY_Z, DROP_Z = 1.0, 0.93


class CanExpert(StageMachine):
    """Privileged-state pick-and-place for ``PickPlaceCan``."""

    first = "approach"

    def reset(self) -> None:
        super().reset()
        suite = self.env.suite_env
        self.arm = Arm(suite)
        self.rot = top_down(yaw_of(self.arm.rot))
        self.can_body = suite.obj_body_id["Can"]
        self.grasp_xy = np.zeros(2)

    @property
    def can(self) -> np.ndarray:
        return np.array(self.env.suite_env.sim.data.body_xpos[self.can_body])

    def held(self) -> bool:
        """The can is still between the fingers."""
        offset = self.can - self.arm.pos
        return bool(np.linalg.norm(offset[:2]) < 0.03 and abs(offset[2]) < 0.04)

    def stage_approach(self) -> np.ndarray:
        target = self.can + [0.0, 0.0, 0.10]
        error = target - self.arm.pos
        if np.linalg.norm(error[:2]) < 0.01 and abs(error[2]) < 0.02:
            self.goto("descend")
        return self.arm.to(target, self.rot, OPEN)

    def stage_descend(self) -> np.ndarray:
        target = self.can
        error = np.linalg.norm(target - self.arm.pos)
        # near the edge of its reach the arm can settle a centimetre short: accept that
        if error < 0.01 or (self.ticks > 20 and error < 0.02):
            self.goto("close")
        return self.arm.to(target, self.rot, OPEN, gain=2.0)

    def stage_close(self) -> np.ndarray:
        if self.ticks >= 10:
            self.grasp_xy = self.arm.pos[:2]
            self.goto("lift")
        return self.arm.to(self.can, self.rot, CLOSE)

    def stage_lift(self) -> np.ndarray:
        return self._carry_to(np.r_[self.grasp_xy, CARRY_Z], next_stage="carry", tol=0.02)

    def stage_carry(self) -> np.ndarray:
        return self._carry_to(np.r_[DROP_XY, CARRY_Z], next_stage="lower", tol=0.01)

    def stage_lower(self) -> np.ndarray:
        return self._carry_to(np.r_[DROP_XY, DROP_Z], next_stage="release", tol=0.01)

    def _carry_to(self, target: np.ndarray, next_stage: str, tol: float) -> np.ndarray:
        if not self.held():
            self.goto("approach")
        elif np.linalg.norm(target - self.arm.pos) < tol:
            self.goto(next_stage)
        return self.arm.to(target, self.rot, CLOSE)

    def stage_release(self) -> np.ndarray:
        if self.ticks >= 8:
            self.goto("retreat")
        return self.arm.to(np.r_[DROP_XY, DROP_Z], self.rot, OPEN)

    def stage_retreat(self) -> np.ndarray:
        if self.env.success() and self.ticks >= 3:
            self.done = True
        return self.arm.to(np.r_[DROP_XY, CARRY_Z], self.rot, OPEN)
