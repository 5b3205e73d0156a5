"""Turns a :class:`~.scene.Scene` into pymunk spaces.

:func:`plan_scene` does the part shared by every copy of a level once: bodies welded by
fixed joints are merged into one rigid body (mass, centre of mass and moment of inertia
combined from the stored values), each body gets a collision bitmask (category ``1 << i``;
joint-linked bodies, incompatible collision modes and the level's exceptions masked out),
and motors and thrusters are expressed in the merged bodies' frames. :func:`build_space`
then creates one pymunk space from that plan.

Example:
    >>> from rapac_rl.envs.kinetix.scene import load_scene
    >>> plan = plan_scene(load_scene("h17_unicycle"))
    >>> built = build_space(plan)
    >>> len(built.bodies) == plan.num_dynamic
    True
    >>> built.space.step(PHYSICS_DT)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymunk
from pymunk._chipmunk import lib as _cp

from .scene import CollisionMode, Role, Scene, components

PHYSICS_DT = 1.0 / 60.0
SOLVER_ITERATIONS = 10
COLLISION_SLOP = 0.01
COLLISION_BIAS = 0.8**60  # ~ Baumgarte 0.2 per step at 60 Hz
# Kinetix's pair friction is 0.4 * sqrt(f_a^2 + f_b^2); pymunk multiplies the shapes'
# values, so sqrt(0.4 * sqrt(2)) ~ 0.752 per unit friction gives the same pair for f = 1.
FRICTION_SCALE = math.sqrt(0.4 * math.sqrt(2.0))
MOTOR_SPEED = 6.0  # rad/s per unit action and unit motor speed
MOTOR_POWER = 900.0
MOTOR_DECAY = 0.1
MOTOR_LIMIT_TAPER = 0.1  # rad: the motor fades within this distance of a joint limit
THRUSTER_POWER = 10.0
JOINT_POSITION_CORRECTION = 0.7  # jax2d's share of a revolute gap closed per solver iteration
START_GAP_TOLERANCE = 1e-4  # m; the level files' float32 anchors leave start gaps below 1e-6
MAX_VELOCITY = 100.0  # Kinetix clips each velocity component to +-100 m/s
MAX_ANGULAR_VELOCITY = 50.0  # and angular velocities to +-50 rad/s

# which collision modes (bit m for mode m) each Kinetix collision mode collides with
_MODES_COLLIDE = {CollisionMode.ONLY_MODE_2: 0b100, CollisionMode.NORMAL: 0b110,
                  CollisionMode.EVERYTHING: 0b111}


def _rot(angle: float, v) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


@dataclass(frozen=True)
class MotorPlan:
    """A motor in rigid-body terms; ``a``/``b`` are dynamic-body indices, -1 for static."""

    a: int
    b: int
    binding: int
    target_speed: float  # rad/s per unit action
    gain: float  # impulse per unit tanh(0.1 e) per physics step
    angle_offset: float  # Kinetix relative rotation = angle_b - angle_a + angle_offset
    limits: tuple[float, float] | None


@dataclass(frozen=True)
class ThrusterPlan:
    body: int  # dynamic-body index
    binding: int
    local_point: tuple[float, float]
    local_force: tuple[float, float]  # force per unit action, in the body's frame


@dataclass(frozen=True, eq=False)
class ScenePlan:
    """Everything a copy of the level needs, computed once per level.

    Attributes:
        body_of_shape: for each scene body, its rigid body (dynamic index) or -1 if static.
        collision_mask: [S] bitmask of the bodies each body collides with (body i is
            category ``1 << i``): collision modes, joints and the level's exceptions.
        shape_offset: [S, 2] position of each scene body in its rigid body's frame (world
            frame for static ones); ``shape_angle``: [S] its rotation offset.
        dynamic_pose: [D, 3] start pose (x, y, angle) of each dynamic rigid body, with the level
            file's revolute gaps closed as jax2d's first physics step closes them
            (:func:`_close_start_gaps`).
    """

    scene: Scene
    body_of_shape: np.ndarray
    shape_offset: np.ndarray
    shape_angle: np.ndarray
    collision_mask: np.ndarray
    dynamic_members: tuple[tuple[int, ...], ...]
    dynamic_pose: np.ndarray
    dynamic_mass: np.ndarray
    dynamic_moment: np.ndarray
    motors: tuple[MotorPlan, ...]
    thrusters: tuple[ThrusterPlan, ...]

    @property
    def num_dynamic(self) -> int:
        return len(self.dynamic_members)

    @cached_property
    def dynamic_shapes(self) -> np.ndarray:
        """Indices of the scene bodies that belong to a dynamic rigid body."""
        return np.flatnonzero(self.body_of_shape >= 0)

    @cached_property
    def dynamic_shape_offset(self) -> np.ndarray:
        """Offsets of :attr:`dynamic_shapes` in their rigid body's frame, as x + iy."""
        offset = self.shape_offset[self.dynamic_shapes]
        return offset[:, 0] + 1j * offset[:, 1]

    @cached_property
    def dynamic_shape_turn(self) -> np.ndarray:
        """exp(i * rotation offset) of :attr:`dynamic_shapes` in their rigid body."""
        return np.exp(1j * self.shape_angle[self.dynamic_shapes])


def _local_anchor(shape_offset: np.ndarray, shape_angle: np.ndarray, shape: int, anchor) -> np.ndarray:
    """A joint anchor on scene body ``shape`` in its rigid body's frame (the world's for static ones)."""
    return shape_offset[shape] + _rot(shape_angle[shape], anchor)


def _close_start_gaps(scene: Scene, body_of_shape: np.ndarray, shape_offset: np.ndarray,
                      shape_angle: np.ndarray, poses: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """The start poses [D, 3] with every revolute joint's gap closed, as jax2d closes it.

    jax2d moves the two bodies of a revolute joint towards each other by 0.7 of their anchors'
    gap per solver iteration, shared by inverse mass and without turning them, so a gap stored
    in a level file (catcher_v3's arm starts 0.14 m off its floor pivot) is gone within the
    first physics step. Chipmunk's pivot closes it with a bias velocity instead, which stays in
    the bodies' velocities: catcher_v3's arm rose at up to 0.98 m/s after one control step, and took
    25 to settle, where the reference's is at rest. Iterating jax2d's correction to convergence
    gives its translations (unique for the levels' joint trees). Levels whose gaps are only the
    files' rounding (below :data:`START_GAP_TOLERANCE`) keep their stored poses bit for bit.
    """
    joints = [(body_of_shape[j.a], body_of_shape[j.b],
               _local_anchor(shape_offset, shape_angle, j.a, j.anchor_a),
               _local_anchor(shape_offset, shape_angle, j.b, j.anchor_b))
              for j in scene.joints if not j.fixed and body_of_shape[j.a] != body_of_shape[j.b]]
    inverse_mass = np.append(1.0 / masses, 0.0)  # index -1: static
    position = np.vstack([poses[:, :2], np.zeros((1, 2))])
    angle = np.append(poses[:, 2], 0.0)

    def gap(a: int, b: int, anchor_a: np.ndarray, anchor_b: np.ndarray) -> np.ndarray:
        return position[b] + _rot(angle[b], anchor_b) - position[a] - _rot(angle[a], anchor_a)

    if not joints or max(np.linalg.norm(gap(*j)) for j in joints) < START_GAP_TOLERANCE:
        return poses
    for _ in range(1000):
        for a, b, anchor_a, anchor_b in joints:
            share = JOINT_POSITION_CORRECTION * gap(a, b, anchor_a, anchor_b) / (inverse_mass[a] + inverse_mass[b])
            position[a] += share * inverse_mass[a]
            position[b] -= share * inverse_mass[b]
        position[-1] = 0.0
        if max(np.linalg.norm(gap(*j)) for j in joints) < 1e-12:
            break
    closed = poses.copy()
    closed[:, :2] = position[:-1]
    return closed


def _collision_masks(scene: Scene) -> np.ndarray:
    matrix = scene.collision_matrix()
    modes = [CollisionMode(b.collision_mode) for b in scene.bodies]
    masks = np.zeros(len(modes), dtype=np.int64)
    for i, mode_i in enumerate(modes):
        for k, mode_k in enumerate(modes):
            if matrix[i][k] and _MODES_COLLIDE[mode_i] & (1 << mode_k):
                masks[i] |= 1 << k
    return masks


def plan_scene(scene: Scene) -> ScenePlan:
    """Merges welded bodies, assigns collision groups and rewrites motors and thrusters."""
    n = len(scene.bodies)
    rigid = components(n, [(j.a, j.b) for j in scene.joints if j.fixed])
    members = [tuple(i for i in range(n) if rigid[i] == r) for r in range(max(rigid) + 1)]

    body_of_shape = np.full(n, -1)
    shape_offset = np.zeros((n, 2))
    shape_angle = np.zeros(n)
    dyn_members, poses, masses, moments = [], [], [], []
    for group in members:
        bodies = [scene.bodies[i] for i in group]
        if any(b.static for b in bodies):  # welded to something static: static as a whole
            for i in group:
                shape_offset[i] = scene.bodies[i].position
                shape_angle[i] = scene.bodies[i].rotation
            continue
        mass = sum(b.mass for b in bodies)
        com = sum(b.mass * np.asarray(b.position) for b in bodies) / mass
        moment = sum(b.inertia + b.mass * float(np.sum((np.asarray(b.position) - com) ** 2))
                     for b in bodies)
        angle = bodies[0].rotation
        for i, b in zip(group, bodies):
            body_of_shape[i] = len(dyn_members)
            shape_offset[i] = _rot(-angle, np.asarray(b.position) - com)
            shape_angle[i] = b.rotation - angle
        dyn_members.append(group)
        poses.append((com[0], com[1], angle))
        masses.append(mass)
        moments.append(moment)
    moments_arr = np.asarray(moments, dtype=np.float64)

    def inv_inertia(i: int) -> float:
        # jax2d's motor kicks the jointed shape alone, with that shape's own inertia as its axial
        # mass; the weld then shares the spin with the rest of its rigid body
        return 0.0 if body_of_shape[i] < 0 else 1.0 / scene.bodies[i].inertia

    motors = []
    for j in scene.joints:
        if j.motor is None or (body_of_shape[j.a] < 0 and body_of_shape[j.b] < 0):
            continue
        inv_a, inv_b = inv_inertia(j.a), inv_inertia(j.b)
        motors.append(MotorPlan(
            a=int(body_of_shape[j.a]), b=int(body_of_shape[j.b]), binding=j.motor.binding,
            target_speed=j.motor.speed * MOTOR_SPEED,
            gain=MOTOR_POWER * j.motor.power * PHYSICS_DT / (inv_a + inv_b),
            angle_offset=float(shape_angle[j.b] - shape_angle[j.a] - j.rotation),
            limits=j.limits,
        ))

    thrusters = []
    for t in scene.thrusters:
        if body_of_shape[t.body] < 0:
            continue
        point = shape_offset[t.body] + _rot(shape_angle[t.body], t.anchor)
        direction = shape_angle[t.body] + t.rotation
        force = t.power * THRUSTER_POWER
        thrusters.append(ThrusterPlan(
            body=int(body_of_shape[t.body]), binding=t.binding,
            local_point=(float(point[0]), float(point[1])),
            local_force=(force * math.cos(direction), force * math.sin(direction)),
        ))

    dynamic_pose = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    dynamic_mass = np.asarray(masses, dtype=np.float64)
    return ScenePlan(
        scene=scene,
        body_of_shape=body_of_shape,
        shape_offset=shape_offset,
        shape_angle=shape_angle,
        collision_mask=_collision_masks(scene),
        dynamic_members=tuple(dyn_members),
        dynamic_pose=_close_start_gaps(scene, body_of_shape, shape_offset, shape_angle, dynamic_pose,
                                       dynamic_mass),
        dynamic_mass=dynamic_mass,
        dynamic_moment=moments_arr,
        motors=tuple(motors),
        thrusters=tuple(thrusters),
    )


@dataclass
class BuiltSpace:
    """One pymunk copy of a level.

    ``contacts`` is a bool array [2] the collision handlers set to True when the green
    body touches a red (``[0]``) or a blue (``[1]``) one; the caller clears it.
    :meth:`restart` puts the copy back exactly in the state :func:`build_space` left it in.
    """

    space: pymunk.Space
    bodies: list[pymunk.Body]  # dynamic rigid bodies, in plan order
    shapes: list[pymunk.Shape]  # one per scene body, in the order they were added
    contacts: np.ndarray
    motors: list[pymunk.SimpleMotor]  # one per plan motor, driven by the caller
    start_pose: np.ndarray  # [D, 3] (x, y, angle) of each body in ``bodies`` at the start
    constraints: list[pymunk.Constraint]  # all, in the order they were added
    start_max_force: list[float]  # of each of ``constraints`` at the start

    def restart(self) -> None:
        """Puts the copy back at the level's start state, as if it had just been built.

        Tens of times cheaper than building a new space, and the same trajectories bit for
        bit (tests/test_kinetix_reset.py checks it on every level): besides the bodies'
        poses and velocities, chipmunk carries state from one step to the next, and all of it
        goes back to a new space's:

        - the contact caches (arbiters with their accumulated impulses) and the spatial
          index (its tree and cached pairs): every shape leaves the space and comes back in
          its original order, under its original id (the shape id counter restarts at 0);
        - the constraints' accumulated impulses and the bodies' bias velocities: one physics
          step with no shape in the space and every constraint's force limit at 0 clamps
          each accumulated impulse to 0 (every constraint of these scenes clamps it to
          ``max_force * dt``) and spends the bias velocities; the force limits and the
          motors' rates then go back to their start values;
        - the previous time step, whose ratio to the next scales the warm-starting impulses:
          back to 0, as in a space never stepped.
        """
        space = self.space._space
        shapes = [shape._shape for shape in self.shapes]
        constraints = [constraint._constraint for constraint in self.constraints]
        for shape in shapes:
            _cp.cpSpaceRemoveShape(space, shape)
        for constraint in constraints:
            _cp.cpConstraintSetMaxForce(constraint, 0.0)
        _cp.cpSpaceStep(space, PHYSICS_DT)
        for constraint, max_force in zip(constraints, self.start_max_force):
            _cp.cpConstraintSetMaxForce(constraint, max_force)
        for motor in self.motors:
            _cp.cpSimpleMotorSetRate(motor._constraint, 0.0)
        for body, (x, y, angle) in zip(self.bodies, self.start_pose.tolist()):
            handle = body._body
            _cp.cpBodySetPosition(handle, (x, y))
            _cp.cpBodySetAngle(handle, angle)
            _cp.cpBodySetVelocity(handle, (0.0, 0.0))
            _cp.cpBodySetAngularVelocity(handle, 0.0)
        _cp.cpSpaceSetShapeIDCounter(space, 0)
        for shape in shapes:
            _cp.cpSpaceAddShape(space, shape)
        _cp.cpSpaceSetCurrentTimeStep(space, 0.0)
        self.contacts[:] = False


def _touch(arbiter: pymunk.Arbiter, space: pymunk.Space, flag: tuple[np.ndarray, int]) -> None:
    flag[0][flag[1]] = True


def build_space(plan: ScenePlan, contacts: np.ndarray | None = None) -> BuiltSpace:
    """Creates a pymunk space for ``plan`` at the level's start state.

    Args:
        plan: the level, from :func:`plan_scene`.
        contacts: a bool array [2] for the role-contact flags (e.g. a row of a [N, 2]
            array shared by several spaces); a new one is made if omitted.
    """
    scene = plan.scene
    space = pymunk.Space()
    space.gravity = scene.gravity
    space.iterations = SOLVER_ITERATIONS
    space.collision_slop = COLLISION_SLOP
    space.collision_bias = COLLISION_BIAS

    bodies = []
    for k, group in enumerate(plan.dynamic_members):
        body = pymunk.Body(float(plan.dynamic_mass[k]), float(plan.dynamic_moment[k]))
        x, y, angle = plan.dynamic_pose[k]
        body.position = (float(x), float(y))
        body.angle = float(angle)
        bodies.append(body)
    space.add(*bodies)

    def body_of(i: int) -> pymunk.Body:
        k = plan.body_of_shape[i]
        return space.static_body if k < 0 else bodies[k]

    shapes = []
    for i, b in enumerate(scene.bodies):
        transform = pymunk.Transform.translation(*plan.shape_offset[i]).rotated(
            float(plan.shape_angle[i]))
        if b.kind == "circle":
            shape = pymunk.Circle(body_of(i), b.radius, tuple(plan.shape_offset[i]))
        else:
            shape = pymunk.Poly(body_of(i), b.vertices, transform)
        shape.friction = FRICTION_SCALE * b.friction
        shape.elasticity = b.restitution
        shape.collision_type = b.role
        shape.filter = pymunk.ShapeFilter(categories=1 << i, mask=int(plan.collision_mask[i]))
        shapes.append(shape)
    space.add(*shapes)

    for j in scene.joints:
        a, b = body_of(j.a), body_of(j.b)
        if j.fixed or a is b:
            continue
        anchor_a = _local_anchor(plan.shape_offset, plan.shape_angle, j.a, j.anchor_a)
        anchor_b = _local_anchor(plan.shape_offset, plan.shape_angle, j.b, j.anchor_b)
        constraints = [pymunk.PivotJoint(a, b, tuple(anchor_a), tuple(anchor_b))]
        if j.limits is not None:
            offset = plan.shape_angle[j.b] - plan.shape_angle[j.a] - j.rotation
            constraints.append(pymunk.RotaryLimitJoint(
                a, b, j.limits[0] - offset, j.limits[1] - offset))
        for c in constraints:
            c.collide_bodies = False
        space.add(*constraints)

    motors = []
    for m in plan.motors:
        motor = pymunk.SimpleMotor(bodies[m.a] if m.a >= 0 else space.static_body,
                                   bodies[m.b] if m.b >= 0 else space.static_body, 0.0)
        motor.max_force = 0.0
        motor.collide_bodies = False
        motors.append(motor)
    space.add(*motors)

    contacts = np.zeros(2, dtype=bool) if contacts is None else contacts
    space.on_collision(Role.GREEN, Role.RED, pre_solve=_touch, data=(contacts, 0))
    space.on_collision(Role.GREEN, Role.BLUE, pre_solve=_touch, data=(contacts, 1))
    constraints = list(space.constraints)
    return BuiltSpace(space=space, bodies=bodies, shapes=shapes, contacts=contacts, motors=motors,
                      start_pose=plan.dynamic_pose, constraints=constraints,
                      start_max_force=[c.max_force for c in constraints])
