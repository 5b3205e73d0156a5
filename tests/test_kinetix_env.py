"""Tests of the pymunk Kinetix levels: scenes, physics, the batched torchrl env (gymnasium: test_kinetix_gym.py)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pymunk
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from rapac_rl.envs import list_envs, make_env
from rapac_rl.envs.kinetix import LEVELS, Role, SceneBatch, load_scene, make_kinetix_env, render_scene
from rapac_rl.envs.kinetix.batch import body_poses, pivot_gaps
from rapac_rl.envs.kinetix.builder import PHYSICS_DT
from rapac_rl.envs.kinetix.importer import KINETIX_GRAVITY, import_kinetix_level
from rapac_rl.envs.kinetix.scene import Scene, components

REFERENCE = Path(os.environ.get("KINETIX_LEVELS",
                                Path(__file__).parents[2] / "shared/kinetix/levels"))


def quiet_env(level: str, num_envs: int = 1):
    return make_kinetix_env(level, num_envs=num_envs, seed=0, action_noise=0.0)


def test_levels_are_listed():
    assert len(LEVELS) == 12
    assert {f"kinetix/{level}" for level in LEVELS} <= set(list_envs())


@pytest.mark.parametrize("level", LEVELS)
def test_random_actions_stay_finite(level):
    sim = SceneBatch(level, num_envs=4)
    rng = np.random.default_rng(0)
    for _ in range(256):  # no resets: copies keep simulating after any contact
        action = rng.uniform(-1, 1, size=(4, 6))
        action[:, 4:] = np.clip(action[:, 4:], 0, 1)
        sim.step(action)
    state = sim.get_state()
    assert np.isfinite(state).all()
    assert np.abs(state[..., :2]).max() < 100


@pytest.mark.parametrize("level", LEVELS)
def test_check_env_specs(level):
    env = make_env(f"kinetix/{level}", num_envs=3, seed=1)
    check_env_specs(env)
    td = env.rand_step(env.reset())
    assert td["next", "observation"].dtype == torch.float32
    assert td["next", "observation"].shape == (3, 12 * len(load_scene(level).bodies))
    assert td["next", "success"].dtype == torch.bool and td["next", "success"].shape == (3, 1)


def place_green_on(env, target: int, depth: float = 0.01) -> None:
    """Lowers the green body (all copies, at rest) ``depth`` into ``target`` from above.

    The green body's whole jointed assembly moves with it, so that no joint is stretched,
    turned upside down first if part of it hangs below the green body: then the green
    body is the assembly's lowest point and the contact persists while gravity holds it.
    """
    sim = env.sim
    plan, shapes = sim.plan, sim.copies[0].shapes
    green = sim.scene.role_indices(Role.GREEN)[0]
    labels = components(len(sim.scene.bodies), [(j.a, j.b) for j in sim.scene.joints])
    assembly = [k for k, members in enumerate(plan.dynamic_members)
                if labels[members[0]] == labels[green]]
    parts = [i for k in assembly for i in plan.dynamic_members[k] if i != green]
    state = env.get_physics_state()
    state[:, :, 3:] = 0.0
    centre = np.asarray(body_poses(plan, state)["position"][0, green])
    if any(shapes[i].cache_bb().bottom < shapes[green].cache_bb().bottom for i in parts):
        state[:, assembly, :2] = 2 * centre - state[:, assembly, :2]  # half a turn
        state[:, assembly, 2] += math.pi
    env.set_physics_state(state)
    target_box, green_box = shapes[target].cache_bb(), shapes[green].cache_bb()
    state[:, assembly, 0] += (target_box.left + target_box.right - green_box.left
                              - green_box.right) / 2
    state[:, assembly, 1] += target_box.top - green_box.bottom - depth
    env.set_physics_state(state)


@pytest.mark.parametrize("level", LEVELS)
def test_green_touching_red_fails(level):
    scene = load_scene(level)
    reds = scene.role_indices(Role.RED)
    if not reds:
        pytest.skip(f"{level} has no red body")
    env = quiet_env(level, num_envs=2)
    td = env.reset()
    place_green_on(env, reds[0])
    td.set("action", torch.zeros(2, 6))
    out = env.step(td)["next"]
    assert (out["reward"] == -1).all()
    assert out["terminated"].all() and out["done"].all() and not out["truncated"].any()
    assert not out["success"].any()


@pytest.mark.parametrize("level", LEVELS)
def test_green_touching_blue_succeeds(level):
    env = quiet_env(level, num_envs=2)
    td = env.reset()
    place_green_on(env, load_scene(level).role_indices(Role.BLUE)[0])
    td.set("action", torch.zeros(2, 6))
    out = env.step(td)["next"]
    assert (out["reward"] == 1).all()
    assert out["terminated"].all() and out["success"].all()


def test_no_contact_no_reward_and_truncation():
    env = make_kinetix_env("h17_unicycle", num_envs=2, seed=0, max_steps=5)
    rollout = env.rollout(5, break_when_any_done=False)
    assert (rollout["next", "reward"] == 0).all()
    assert rollout["next", "truncated"][:, -1].all() and not rollout["next", "terminated"].any()


def test_dense_reward_is_negative_distance():
    env = make_kinetix_env("cartpole_thrust", num_envs=1, seed=0, dense_reward=True,
                           action_noise=0.0)
    td = env.reset()
    td.set("action", torch.zeros(1, 6))
    out = env.step(td)["next"]
    position = body_poses(env.sim.plan, env.get_physics_state())["position"][0]
    scene = env.sim.scene
    gap = position[scene.role_indices(Role.GREEN)[0]] - position[scene.role_indices(Role.BLUE)[0]]
    assert out["reward"].item() == pytest.approx(-np.linalg.norm(gap) / 6 / 256, rel=1e-5)


def _rigid_components(env) -> np.ndarray:
    """Joint-connected component of each dynamic rigid body."""
    scene, plan = env.sim.scene, env.sim.plan
    labels = components(len(scene.bodies), [(j.a, j.b) for j in scene.joints])
    return np.asarray([labels[members[0]] for members in plan.dynamic_members])


def _response(env, action) -> np.ndarray:
    td = env.reset()
    td.set("action", torch.as_tensor(action, dtype=torch.float32)[None])
    env.step(td)
    return env.get_physics_state()[0]


BINDINGS = [(level, entry) for level in LEVELS for entry in
            list(load_scene(level).motor_bindings) +
            [4 + b for b in load_scene(level).thruster_bindings]]


@pytest.mark.parametrize("level,entry", BINDINGS)
def test_binding_moves_its_bodies_only(level, entry):
    env = quiet_env(level)
    plan = env.sim.plan
    still = _response(env, np.zeros(6))
    responses = []
    for value in (1.0, -1.0) if entry < 4 else (1.0,):
        action = np.zeros(6)
        action[entry] = value
        responses.append(_response(env, action))
    if entry < 4:
        joints = [m for m in plan.motors if m.binding == entry]
        def spin(s, m):  # w_b - w_a of a joint (static bodies do not turn)
            return (s[m.b, 5] if m.b >= 0 else 0.0) - (s[m.a, 5] if m.a >= 0 else 0.0)

        change = max(abs(spin(r, m) - spin(still, m)) for r in responses for m in joints)
        assert change > 0.05, f"motor {entry} barely turns its joints ({change:.3f} rad/s)"
        driven = {k for m in joints for k in (m.a, m.b) if k >= 0}
    else:
        bodies = {t.body for t in plan.thrusters if 4 + t.binding == entry}
        change = max(np.linalg.norm(responses[0][k, 3:5] - still[k, 3:5]) for k in bodies)
        assert change > 0.05, f"thruster {entry} barely pushes its body ({change:.3f} m/s)"
        driven = bodies
    # bodies neither linked to the driven ones nor near them must not notice
    groups = _rigid_components(env)
    moved = {groups[k] for k in driven}
    shapes = env.sim.copies[0].shapes
    boxes = [shapes[i].cache_bb() for i in range(len(shapes))]
    near = [pymunk.BB(b.left - 0.05, b.bottom - 0.05, b.right + 0.05, b.top + 0.05)
            for k in range(plan.num_dynamic) if groups[k] in moved
            for b in (boxes[i] for i in plan.dynamic_members[k])]
    others = [k for k in range(plan.num_dynamic) if groups[k] not in moved
              and not any(boxes[i].intersects(b) for i in plan.dynamic_members[k] for b in near)]
    for response in responses:
        np.testing.assert_array_equal(response[others], still[others])


@pytest.mark.parametrize("level", ["grasp_easy", "catcher_v3"])
def test_motor_law_routes_each_binding(level):
    """The vectorised motor law only engages the motors bound to the driven entry."""
    sim = SceneBatch(level)
    table = sim._motors
    records = sim._records[:, sim._rows]
    for entry in load_scene(level).motor_bindings:
        action = np.zeros((2, 6))
        action[:, entry] = (1.0, -1.0)  # a motor at a joint limit pulls one way only
        rate, max_force = table.drive(np.repeat(records, 2, axis=0), action)
        bound = np.asarray([m.binding == entry for m in sim.plan.motors])
        assert (max_force[:, bound].max(axis=0) > 0).all() and (max_force[:, ~bound] == 0).all()
        assert (rate[:, ~bound] == 0).all()


@pytest.mark.parametrize("level", ["h17_unicycle", "mjc_swimmer", "trampoline"])
@pytest.mark.parametrize("value", [0.5, -0.5])
def test_motor_pulls_relative_spin_toward_its_target(level, value):
    sim = SceneBatch(level)
    action = np.zeros((1, 6))
    action[0, :4] = value
    for _ in range(3):
        sim.step(action)
    state = sim.get_state()[0]
    for m in sim.plan.motors:
        spin = (state[m.b, 5] if m.b >= 0 else 0.0) - (state[m.a, 5] if m.a >= 0 else 0.0)
        target = m.target_speed * value
        assert 0.0 < spin / target <= 1.05, f"{level}: w_b - w_a = {spin:.2f}, target {target:.2f}"


@pytest.mark.parametrize("level", ["grasp_easy", "mjc_half_cheetah", "catapult", "mjc_walker"])
def test_pivots_hold_under_motor_actions(level):
    """Full motor actions must not pull the revolute joints apart (they once did, by 1.5 m)."""
    scene, sim = load_scene(level), SceneBatch(level, num_envs=2)
    rng = np.random.default_rng(0)
    for t in range(60):
        action = np.zeros((2, 6))
        action[0, :4] = 1.0
        action[1, :4] = np.clip(rng.normal(0.0, 1.0, 4), -1.0, 1.0)
        sim.step(action)
        gap = pivot_gaps(scene, sim.body_poses()).max()
        assert gap < 0.1, f"{level}: a pivot is {gap:.3f} m apart at step {t}"


def test_motors_held_at_their_limits_come_to_rest():
    """Motors that push their joints into the limits hold the swimmer still, as in Kinetix.

    With the motor's fade computed at the pose before the physics step's position update (a
    step stale), the joints cycled about the limit and the swimmer hopped along the floor: it
    moved 0.90 m in these 150 steps.
    """
    sim = SceneBatch("mjc_swimmer")
    action = np.zeros((1, 6))
    action[0, :2] = (1.0, -1.0)
    for _ in range(50):
        sim.step(action)
    start = sim.get_state()[0]
    for _ in range(150):
        sim.step(action)
    moved = np.abs(sim.get_state()[0][:, :2] - start[:, :2]).max()
    assert moved < 0.005, f"the held swimmer moved {moved:.3f} m"


def test_start_pivot_gaps_are_closed_as_jax2d_closes_them():
    """catcher_v3's file stores its arm 0.14 m off its floor pivot (and its cup 0.05 m off the arm);
    jax2d closes both within its first physics step. The port starts with them closed and the arm
    at rest where the reference's is after one control step of zero actions, (1.98384, 1.05435)
    (scripts/kinetix_observation_gap.py catcher_v3 --action 0,0,0,0,0,0 --marks 1 --body 4).
    Chipmunk's pivot pulled the arm in with a bias velocity instead: it rose at 0.76 m/s after that
    step and took 25 to settle. Every other level's gaps are its file's float32 rounding, and those
    levels start at their stored poses."""
    for level in LEVELS:
        scene, sim = load_scene(level), SceneBatch(level)
        gaps = pivot_gaps(scene, sim.body_poses())
        assert gaps.size == 0 or gaps.max() < 1e-6, f"{level}: a start pivot is {gaps.max():.3g} m apart"
        if level != "catcher_v3":
            stored = np.array([b.position for b in scene.bodies])
            np.testing.assert_allclose(sim.body_poses()["position"][0], stored, atol=1e-12, err_msg=level)
    sim = SceneBatch("catcher_v3")
    sim.step(np.zeros((1, 6)))
    poses = sim.body_poses()
    np.testing.assert_allclose(poses["position"][0, 4], (1.98384, 1.05435), atol=1e-3)
    assert np.abs(poses["velocity"][0, 4]).max() < 0.01


def test_a_welded_arm_motor_spins_it_as_in_the_reference():
    """One control step of full motor from rest spins catcher_v3's arm (two welded shapes, merged
    into one body here) at the original Kinetix's -0.5418 rad/s (scripts/kinetix_observation_gap.py
    catcher_v3 --action 1,0,0,0,0,0 --marks 1 --body 4). jax2d's motor kicks the jointed shape with
    that shape's own inertia as its axial mass; with the merged arm's, 4.5 times larger, the port
    spun it at -2.32 rad/s."""
    sim = SceneBatch("catcher_v3")
    action = np.zeros((1, 6))
    action[0, 0] = 1.0
    sim.step(action)
    assert sim.body_poses()["angular_velocity"][0, 4] == pytest.approx(-0.5418, rel=0.01)


def test_thrust_enters_the_position_after_the_velocity():
    """Two physics steps of thrust from rest move the lander by 1.5 times its thrust-gained speed
    times dt beyond free fall, jax2d's order (v += a dt, then x += v dt: 3 a dt^2 against 2 a dt).

    Thrust applied as an impulse before chipmunk's step entered that step's position update too
    and moved it 2.5 times: 9 mm more than the reference in one control step of full thrust on
    cartpole_thrust.
    """
    sim = SceneBatch("hard_lunar_lander", num_envs=2)
    action = np.zeros((2, 6))
    action[1, 4:6] = 1.0
    sim.step(action)
    state = sim.get_state()
    k = sim.plan.thrusters[0].body
    push = state[1, k, :2] - state[0, k, :2]
    kick = state[1, k, 3:5] - state[0, k, 3:5]
    assert np.linalg.norm(kick) > 0.1
    np.testing.assert_allclose(push, 1.5 * kick * PHYSICS_DT, rtol=0.01, atol=1e-6)


def test_thrust_turns_with_the_pose_of_its_physics_step():
    """A spinning lander's thrust points along the body at the pose the step starts from (jax2d's),
    not at chipmunk's pose before its position update, which lags by w dt (0.33 rad here)."""
    sim = SceneBatch("hard_lunar_lander", num_envs=2)
    plan = sim.plan
    k = plan.thrusters[0].body
    assert all(t.body == k for t in plan.thrusters)
    state = sim.get_state()
    state[:, k, 5] = 20.0
    sim.set_state(state)
    action = np.zeros((2, 6))
    action[1, 4:6] = 1.0
    sim.step(action, substeps=1)
    after = sim.get_state()
    kick = after[1, k, 3:5] - after[0, k, 3:5]
    force = np.sum([t.local_force for t in plan.thrusters], axis=0)
    angle = state[0, k, 2]
    turned = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]) @ force
    np.testing.assert_allclose(kick, turned / plan.dynamic_mass[k] * PHYSICS_DT, rtol=1e-6, atol=1e-9)


def test_partial_reset_resets_only_chosen_envs():
    env = make_kinetix_env("hard_lunar_lander", num_envs=4, seed=3)
    td = env.reset()
    start = env.get_physics_state()
    for _ in range(5):
        td = env.step(td.set("action", env.action_spec.rand()))["next"]
    moved = env.get_physics_state()
    assert not np.allclose(moved, start)
    mask = torch.tensor([[True], [False], [True], [False]])
    out = env.reset(td.set("_reset", mask))
    now = env.get_physics_state()
    np.testing.assert_allclose(now[[0, 2]], start[[0, 2]])
    np.testing.assert_array_equal(now[[1, 3]], moved[[1, 3]])
    assert env.step_counts.tolist() == [0, 5, 0, 5]
    assert not out["done"][[0, 2]].any()


def test_seeding_reproduces_noise():
    def applied(seed):
        env = make_kinetix_env("cartpole_thrust", num_envs=2, seed=seed)
        td = env.reset()
        td.set("action", torch.full((2, 6), 0.5))
        return env.step(td)["next", "applied_action"]

    assert torch.equal(applied(7), applied(7))
    assert not torch.equal(applied(7), applied(8))
    assert (applied(7)[:, :4] != 0.5).all()  # noise is on by default


def test_physics_state_round_trip():
    env = quiet_env("cartpole_thrust", num_envs=2)
    td = env.reset()
    action = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.6, 0.3]] * 2)
    for _ in range(10):
        td = env.step(td.set("action", action))["next"]
    snapshot = env.get_physics_state()
    trajectory = []
    for _ in range(20):
        td = env.step(td.set("action", action))["next"]
        trajectory.append(env.get_physics_state())
    env.set_physics_state(snapshot)
    np.testing.assert_array_equal(env.get_physics_state(), snapshot)
    for expected in trajectory:
        td = env.step(td.set("action", action))["next"]
        np.testing.assert_allclose(env.get_physics_state()[..., :3], expected[..., :3], atol=1e-3)


def test_scene_json_round_trip():
    for level in LEVELS:
        scene = load_scene(level)
        assert Scene.from_dict(json.loads(scene.to_json())) == scene


def test_render():
    env = quiet_env("car_launch")
    env.reset()
    image = env.render(0, size=120)
    assert image.shape == (120, 120, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10
    assert render_scene(env.sim.plan).shape == (200, 200, 3)


needs_reference = pytest.mark.skipif(not REFERENCE.exists(),
                                     reason=f"no Kinetix reference levels at {REFERENCE}")


def _v(d) -> list[float]:
    return [d["0"], d["1"]]


def _items(x) -> list:
    return list(x) if isinstance(x, list) else [x[str(k)] for k in range(len(x))]


@needs_reference
@pytest.mark.parametrize("level", LEVELS)
def test_scene_matches_reference(level):
    path = REFERENCE / f"{level}.json"
    scene = load_scene(level)
    assert import_kinetix_level(path, name=level) == scene
    state = json.loads(path.read_text())["env_state"]
    shapes = _items(state["polygon"]) + _items(state["circle"])
    active = [k for k, s in enumerate(shapes) if s["active"]]
    assert list(scene.kinetix_indices) == active
    close = lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)  # noqa: E731
    for body, k in zip(scene.bodies, active):
        ref = shapes[k]
        close(body.position, _v(ref["position"]))
        close(body.rotation, ref["rotation"])
        close(body.mass, 1 / ref["inverse_mass"] if ref["inverse_mass"] else 0.0)
        close(body.inertia, 1 / ref["inverse_inertia"] if ref["inverse_mass"] else 0.0)
        assert (body.friction, body.restitution) == (ref["friction"], ref["restitution"])
        assert (body.collision_mode, body.role) == (ref["collision_mode"], ref["role"])
        if body.kind == "polygon":
            assert k < 12
            close(body.vertices, [_v(ref["vertices"][str(n)]) for n in range(ref["n_vertices"])])
        else:
            close(body.radius, ref["radius"])
    index = {k: i for i, k in enumerate(active)}
    joints = [j for j in _items(state["joint"]) if j["active"]]
    assert len(joints) == len(scene.joints)
    for joint, ref in zip(scene.joints, joints):
        assert (joint.a, joint.b) == (index[ref["a_index"]], index[ref["b_index"]])
        close(joint.anchor_a, _v(ref["a_relative_pos"]))
        close(joint.anchor_b, _v(ref["b_relative_pos"]))
        assert joint.fixed == ref["is_fixed_joint"]
        close(joint.rotation, ref["rotation"])
        if not joint.fixed:
            assert (joint.limits is not None) == ref["motor_has_joint_limits"]
            assert (joint.motor is not None) == ref["motor_on"]
        if joint.motor is not None:
            close([joint.motor.speed, joint.motor.power],
                  [ref["motor_speed"], ref["motor_power"]])
            assert joint.motor.binding == ref["motor_binding"]
    thrusters = [t for t in _items(state["thruster"]) if t["active"]]
    assert len(thrusters) == len(scene.thrusters)
    for thruster, ref in zip(scene.thrusters, thrusters):
        assert thruster.body == index[ref["object_index"]]
        close(thruster.anchor, _v(ref["relative_position"]))
        close([thruster.rotation, thruster.power], [ref["rotation"], ref["power"]])
        assert thruster.binding == ref["thruster_binding"]
    close(scene.gravity, KINETIX_GRAVITY)  # what Kinetix's loader runs, whatever the file says
    # Kinetix's loader recomputes the matrix from the joints: the stored one differs only where
    # catcher_v3's file keeps its green ball and red arm apart, and Kinetix lets them collide
    matrix = [_items(row) for row in _items(state["collision_matrix"])]
    ours = scene.collision_matrix()
    overridden = {(4, 12), (12, 4), (5, 12), (12, 5)} if level == "catcher_v3" else set()
    for i, ki in enumerate(active):
        for j, kj in enumerate(active):
            if i != j:
                assert ours[i][j] == (matrix[ki][kj] or (i, j) in overridden), (i, j)

