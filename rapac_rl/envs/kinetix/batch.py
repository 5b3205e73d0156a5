"""N pymunk copies of one level, stepped together, with the physical state as arrays.

This is the simulator behind :class:`~.env.KinetixEnv` and what planners (e.g. MPPI on
copies of the scene) use directly: :meth:`SceneBatch.get_state` / :meth:`set_state` move
the full physical state of every copy in and out as one ``[N, D, 6]`` float64 array,
rows ``(x, y, angle, vx, vy, angular_velocity)`` of the level's D dynamic rigid bodies
(see :attr:`ScenePlan.dynamic_members` for which scene bodies each row carries).

Example:
    >>> import numpy as np
    >>> sim = SceneBatch("cartpole_thrust", num_envs=4)
    >>> start = sim.get_state()
    >>> action = np.zeros((4, 6)); action[:, 4] = 1.0   # left thruster full on
    >>> reward = sim.step(action)
    >>> sim.set_state(start[:2], env_ids=[0, 1])         # rewind the first two copies
    >>> bool(np.allclose(sim.get_state()[:2], start[:2]))
    True
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pymunk._chipmunk import lib as chipmunk

from .builder import (MAX_ANGULAR_VELOCITY, MAX_VELOCITY, MOTOR_DECAY, MOTOR_LIMIT_TAPER,
                      PHYSICS_DT, BuiltSpace, ScenePlan, build_space, plan_scene)
from .records import BodyRecords
from .scene import Scene, load_scene

FRAME_SKIP = 2
STATE_FIELDS = ("x", "y", "angle", "vx", "vy", "angular_velocity")
# pymunk's batch records are (angle, x, y, vx, vy, w); ours are (x, y, angle, vx, vy, w)
_TO_OURS = [1, 2, 0, 3, 4, 5]
_TO_PYMUNK = [2, 0, 1, 3, 4, 5]
_SPEED_LIMITS = np.array([MAX_VELOCITY, MAX_VELOCITY, MAX_ANGULAR_VELOCITY])  # vx, vy, w


class SceneBatch:
    """``num_envs`` independent pymunk spaces of one level.

    The batch keeps a copy of every body record (``[N, R, 6]``, refreshed after each
    physics step with one batched read per space) so that the motor law runs vectorised
    over all copies and observations need no per-body Python calls. Motors are
    ``SimpleMotor`` constraints whose rate and torque limit follow the Kinetix law at
    every physics step (see :class:`_MotorTable`).

    Args:
        scene: a level name, a :class:`~.scene.Scene` or a :class:`~.builder.ScenePlan`.
        num_envs: number of copies.
    """

    def __init__(self, scene: str | Scene | ScenePlan, num_envs: int = 1) -> None:
        if isinstance(scene, str):
            scene = load_scene(scene)
        self.plan = scene if isinstance(scene, ScenePlan) else plan_scene(scene)
        self.scene = self.plan.scene
        self.num_envs = num_envs
        self.contacts = np.zeros((num_envs, 2), dtype=bool)  # (red, blue) this substep
        self.copies: list[BuiltSpace] = [build_space(self.plan, self.contacts[i])
                                         for i in range(num_envs)]
        self.spaces = [c.space for c in self.copies]
        # pymunk's Space.step wrapper (add/remove queues, post-step callbacks, none of
        # which these scenes use) costs half as much as the C step itself
        self._space_handles = [space._space for space in self.spaces]
        self._io = BodyRecords(self.spaces)
        self._records = self._io.records  # [N, R, 6] in pymunk's layout, kept fresh
        self._rows = np.asarray([self._io.row_of(self.spaces[0], b)
                                 for b in self.copies[0].bodies], dtype=np.int64)
        self._motors = _MotorTable(self.plan)
        self._thrusters = [self._thruster_table(c) for c in self.copies]
        self._motor_handles = [self._motor_table(c) for c in self.copies]

    def _thruster_table(self, copy: BuiltSpace) -> list[tuple]:
        # C body handles, as for the motors: pymunk's wrapper cost about a tenth of a thruster level's step
        return [(copy.bodies[t.body]._body, 4 + t.binding, t.local_force, tuple(t.local_point))
                for t in self.plan.thrusters]

    @staticmethod
    def _motor_table(copy: BuiltSpace) -> list:
        # the C handles: pymunk's property setters cost as much as the physics step
        return [motor._constraint for motor in copy.motors]

    # -- state -------------------------------------------------------------------------
    def get_state(self, env_ids: Sequence[int] | None = None) -> np.ndarray:
        """Physical state ``[len(env_ids) or N, D, 6]`` (float64, rows per :data:`STATE_FIELDS`).

        Poses are taken at the end of the last physics step, as jax2d reports them (see
        :func:`_end_of_step`).
        """
        records = self._records if env_ids is None else self._records[np.asarray(env_ids)]
        return _end_of_step(records[:, self._rows][:, :, _TO_OURS])

    def set_state(self, state: np.ndarray, env_ids: Sequence[int] | None = None) -> None:
        """Writes ``state`` ([len(env_ids) or N, D, 6]) into the spaces; clears contacts.

        Contact and joint warm-starting caches stay as they are (about 2e-5 m of drift
        over 30 steps against a fresh space); :meth:`reset` clears them too.
        """
        ids = list(range(self.num_envs) if env_ids is None else env_ids)
        state = np.asarray(state, dtype=np.float64).reshape(len(ids), self.plan.num_dynamic, 6)
        state = _end_of_step(state, -1.0)
        for n, i in enumerate(ids):
            records = self._records[i].copy()
            records[self._rows] = state[n][:, _TO_PYMUNK]
            self._io.write(i, records)
            self.contacts[i] = False
        self._io.read(ids)

    def reset(self, env_ids: Sequence[int] | None = None) -> None:
        """Puts the chosen copies (all by default) back at the level's start state.

        Each chosen copy is restarted exactly as a freshly built space (see
        :meth:`~.builder.BuiltSpace.restart`), so that no contact or joint warm-starting
        carries over from the previous episode: an episode's trajectory depends only on its
        actions, not on the copy's history.
        """
        ids = list(range(self.num_envs) if env_ids is None else env_ids)
        for i in ids:
            self.copies[i].restart()
        self._io.read(ids)

    # -- dynamics ----------------------------------------------------------------------
    def step(self, action: np.ndarray, substeps: int = FRAME_SKIP) -> np.ndarray:
        """Advances every copy by ``substeps`` physics steps under ``action`` [N, 6].

        Actions are used as given (clip them first). Velocities are clipped to Kinetix's
        limits after each physics step (after the last one only, in levels without
        motors, which never come near them). Returns the sparse reward [N]: per
        substep -1 if green touches red, else +1 if it touches blue, else 0; the control
        step's is that of its first substep with a non-zero one (0 if none), as in
        Kinetix 3.x: a touch in any substep ends the episode.
        """
        action = np.asarray(action, dtype=np.float64)
        actions = action.tolist()
        reward = np.zeros(self.num_envs)
        space_step, apply_force = chipmunk.cpSpaceStep, chipmunk.cpBodyApplyForceAtWorldPoint
        get_angle, get_spin, get_position = (chipmunk.cpBodyGetAngle, chipmunk.cpBodyGetAngularVelocity,
                                             chipmunk.cpBodyGetPosition)
        for substep in range(substeps):
            if self._motors:
                self._drive_motors(action)
            for space, thrusters, act in zip(self._space_handles, self._thrusters, actions):
                for body, entry, (fx, fy), (px, py) in thrusters:
                    a = act[entry]
                    if a:
                        # a force, so that chipmunk adds it to the velocity after its position
                        # update, as jax2d does; turned with the body at the step's pose (see
                        # _end_of_step), as jax2d turns it
                        angle = get_angle(body) + get_spin(body) * PHYSICS_DT
                        cos, sin = math.cos(angle), math.sin(angle)
                        centre = get_position(body)
                        apply_force(body, (a * (cos * fx - sin * fy), a * (sin * fx + cos * fy)),
                                    (centre.x + cos * px - sin * py, centre.y + sin * px + cos * py))
                space_step(space, PHYSICS_DT)
            if self._motors or substep == substeps - 1:  # motors need fresh spins
                self._io.read()
                self._clip_velocities()
            red, blue = self.contacts[:, 0], self.contacts[:, 1]
            touched = np.where(red, -1.0, np.where(blue, 1.0, 0.0))
            np.copyto(reward, touched, where=reward == 0.0)
            self.contacts[:] = False
        return reward

    def _drive_motors(self, action: np.ndarray) -> None:
        """Sets every copy's motor constraints from the Kinetix law at the current spins."""
        rate, max_force = self._motors.drive(self._records[:, self._rows], action)
        set_rate, set_max_force = chipmunk.cpSimpleMotorSetRate, chipmunk.cpConstraintSetMaxForce
        for handles, rates, forces in zip(self._motor_handles, rate.tolist(), max_force.tolist()):
            for handle, r, f in zip(handles, rates, forces):
                set_rate(handle, r)
                set_max_force(handle, f)

    def _clip_velocities(self) -> None:
        """Kinetix's velocity limits, written back only into the copies that exceed them."""
        too_fast = np.abs(self._records[:, :, 3:]) > _SPEED_LIMITS
        if not too_fast.any():
            return
        for i in np.flatnonzero(too_fast.any(axis=(1, 2))):
            np.clip(self._records[i, :, 3:], -_SPEED_LIMITS, _SPEED_LIMITS,
                    out=self._records[i, :, 3:])
            self._io.write(i, self._records[i])

    # -- geometry ----------------------------------------------------------------------
    def body_poses(self, env_ids: Sequence[int] | None = None) -> dict[str, np.ndarray]:
        """World pose and velocity of every scene body; see :func:`body_poses`."""
        return body_poses(self.plan, self.get_state(env_ids))


def _end_of_step(state: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """Chipmunk's body poses [..., 6] (our layout) moved to the end of their physics step (a copy).

    Chipmunk integrates a step's positions first, with the previous step's velocities, then
    detects contacts and solves the velocities; jax2d solves first and integrates the
    positions last. Both therefore detect contacts at the same poses and solve the same
    velocities, but after a step chipmunk's poses are one position update behind jax2d's:
    ``x + v dt`` (and ``angle + w dt``) is the pose jax2d reports, and the one chipmunk's
    next step starts from. ``sign = -1`` undoes it (to write a state back).
    """
    state = np.array(state, dtype=np.float64)
    state[..., 0:3] += sign * PHYSICS_DT * state[..., 3:6]
    return state


class _MotorTable:
    """All motors of a level as arrays, for the motor law vectorised over copies.

    Kinetix pulls the relative spin ``w_b - w_a`` toward ``speed * action`` with the
    impulse ``gain * tanh(0.1 e)`` once per physics step, outside its solver. Applied that
    way in pymunk, the kick overshoots (a power-3 motor changes ``e`` by about 4.5 e per
    step) and the pivots come apart by up to a metre. Here each motor is a
    ``SimpleMotor`` constraint solved together with the pivots: it drives the relative
    spin to the same target with an impulse capped at the law's ``|gain * tanh(0.1 e)|``
    (``e`` at the start of the physics step), so it pulls exactly as hard as the law
    whenever the law would not overshoot its target, and stops at the target otherwise.
    The fade near a joint limit is taken at the pose the step starts from, as in jax2d.
    """

    def __init__(self, plan: ScenePlan) -> None:
        motors = plan.motors
        d = plan.num_dynamic
        self.count = len(motors)
        # index d stands for "static": a zero column appended to the state
        self.a = np.asarray([m.a if m.a >= 0 else d for m in motors], dtype=np.int64)
        self.b = np.asarray([m.b if m.b >= 0 else d for m in motors], dtype=np.int64)
        self.binding = np.asarray([m.binding for m in motors], dtype=np.int64)
        self.speed = np.asarray([m.target_speed for m in motors])
        self.gain = np.asarray([m.gain for m in motors])
        self.offset = np.asarray([m.angle_offset for m in motors])
        inf = np.inf
        self.low = np.asarray([m.limits[0] + MOTOR_LIMIT_TAPER if m.limits else -inf
                               for m in motors])
        self.high = np.asarray([m.limits[1] - MOTOR_LIMIT_TAPER if m.limits else inf
                                for m in motors])

    def __bool__(self) -> bool:
        return self.count > 0

    def drive(self, records: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``SimpleMotor`` settings ``(rate, max_force)``, each [N, M], from pymunk records [N, D, 6].

        Chipmunk's motor drives ``w_b - w_a`` to ``-rate``, with at most ``max_force * dt``
        of impulse per physics step.
        """
        n = records.shape[0]
        pad = np.zeros((n, 1))
        w = np.concatenate([records[:, :, 5], pad], axis=1)
        # the step about to run first moves the records' poses by w dt; jax2d fades its motor
        # at that pose, and its joint limits act there too (see _end_of_step)
        angle = np.concatenate([records[:, :, 0] + PHYSICS_DT * records[:, :, 5], pad], axis=1)
        a = action[:, self.binding]
        target = self.speed * a
        impulse = self.gain * np.abs(np.tanh(MOTOR_DECAY * (w[:, self.b] - w[:, self.a] - target)))
        # fade out within 0.1 rad of a limit, unless driving away from it
        rel = angle[:, self.b] - angle[:, self.a] + self.offset
        excess = rel - np.clip(rel, self.low, self.high)
        taper = np.clip(1.0 - np.abs(excess) / MOTOR_LIMIT_TAPER, 0.0, 1.0)
        away = (excess == 0) | (np.sign(excess) != np.sign(a))
        impulse *= np.where(away, 1.0, taper) * (a != 0)
        return -target, impulse / PHYSICS_DT


def dynamic_shape_kinematics(plan: ScenePlan, state: np.ndarray):
    """Complex world kinematics [N, S_dyn] of the bodies in :attr:`ScenePlan.dynamic_shapes`.

    Returns ``(position, velocity, heading, angular_velocity)``: position and velocity of
    each body's centroid as x + iy, ``heading`` = exp(i * rotation) and w (real).
    """
    rows = state[:, plan.body_of_shape[plan.dynamic_shapes]]  # [N, S_dyn, 6]
    turn = np.exp(1j * rows[..., 2])
    arm = turn * plan.dynamic_shape_offset  # centroid relative to the body's centre
    w = rows[..., 5]
    position = rows[..., 0] + 1j * rows[..., 1] + arm
    velocity = rows[..., 3] + 1j * rows[..., 4] + 1j * w * arm
    return position, velocity, turn * plan.dynamic_shape_turn, w


def body_poses(plan: ScenePlan, state: np.ndarray) -> dict[str, np.ndarray]:
    """World pose and velocity of every scene body from physical states [N, D, 6].

    Returns ``position`` [N, S, 2], ``angle`` [N, S], ``velocity`` [N, S, 2] (of each
    body's own centroid) and ``angular_velocity`` [N, S]; static bodies have zero velocity.
    """
    n, dyn = state.shape[0], plan.dynamic_shapes
    pos, vel, heading, w = dynamic_shape_kinematics(plan, state)
    position = np.repeat(plan.shape_offset[None], n, axis=0)
    position[:, dyn] = np.stack([pos.real, pos.imag], axis=-1)
    angle = np.repeat(plan.shape_angle[None], n, axis=0)
    angle[:, dyn] = np.angle(heading)
    velocity = np.zeros_like(position)
    velocity[:, dyn] = np.stack([vel.real, vel.imag], axis=-1)
    angular_velocity = np.zeros_like(angle)
    angular_velocity[:, dyn] = w
    return {"position": position, "angle": angle, "velocity": velocity,
            "angular_velocity": angular_velocity}


def pivot_gaps(scene: Scene, poses: dict[str, np.ndarray]) -> np.ndarray:
    """World distance [N, J] between the two anchors of every revolute joint.

    ``poses`` comes from :func:`body_poses`; a perfect pivot keeps its gap at 0.
    """
    position, angle = poses["position"], poses["angle"]

    def world(body: int, anchor) -> np.ndarray:
        c, s = np.cos(angle[:, body]), np.sin(angle[:, body])
        return position[:, body] + np.stack([c * anchor[0] - s * anchor[1],
                                             s * anchor[0] + c * anchor[1]], axis=-1)

    gaps = [np.linalg.norm(world(j.a, j.anchor_a) - world(j.b, j.anchor_b), axis=-1)
            for j in scene.joints if not j.fixed]
    return np.stack(gaps, axis=1) if gaps else np.zeros((position.shape[0], 0))


__all__ = ["SceneBatch", "STATE_FIELDS", "FRAME_SKIP", "body_poses", "dynamic_shape_kinematics",
           "pivot_gaps"]
