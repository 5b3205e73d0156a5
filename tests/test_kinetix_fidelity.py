"""The fidelity comparison against the original Kinetix: its commands' argument errors and the
state conversions (fast) and, where the reference venv is installed, the comparison itself on
one level and the reference as a torchrl env (slow)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch

from rapac_rl.cli import kinetix_fidelity, kinetix_reference_eval
from rapac_rl.envs.kinetix.batch import SceneBatch, body_poses
from rapac_rl.envs.kinetix.env import execute_action
from rapac_rl.envs.kinetix.fidelity import action_sequences, drift
from rapac_rl.envs.kinetix.reference import SETUP_HINT, reference_available
from rapac_rl.envs.kinetix.reference_env import ReferenceKinetixEnv, rigid_state

from project_scripts import load_script

needs_reference = pytest.mark.skipif(
    not reference_available(), reason=f"the Kinetix reference venv or its level files are missing: {SETUP_HINT}")


@pytest.mark.parametrize("argv, message", [
    (["--levels", "nowhere"], "argument --levels: invalid choice: 'nowhere'"),
    (["--kinds", "noisy"], "argument --kinds: invalid choice: 'noisy'"),
    (["--steps", "300"], "--steps 300: an episode has at most 256 steps"),
    (["--steps", "0"], "argument --steps"),
    (["--steps", "50"], "--marks 5 25 100 256: every mark must be <= --steps 50"),
    (["--tag", "a/b"], "--tag 'a/b': need a plain file name"),
    (["--records", "/nonexistent", "--levels", "catapult"], "--records /nonexistent: no action record for catapult"),
])
def test_argument_errors_name_the_bad_value(argv, message, capsys):
    with pytest.raises(SystemExit) as refused:
        kinetix_fidelity.parse_args(argv)
    err = capsys.readouterr().err
    assert refused.value.code == 2 and message in err and "--help" in err


def test_replay_counts_the_records_that_still_end_as_recorded(tmp_path):
    kinetix_fidelity.main(["--replay", "--levels", "car_launch", "--sequences", "2",
                           "--out", str(tmp_path), "--tag", "r"])
    result = json.loads((tmp_path / "r.json").read_text())["levels"]["car_launch"]
    assert result == {"episodes": 2, "as_recorded": 2, "changed": []}
    assert "car_launch            2/2" in (tmp_path / "r.txt").read_text()


def test_the_commands_sequence_kinds_and_marks_are_the_librarys():
    from rapac_rl.envs.kinetix import fidelity

    assert (kinetix_fidelity.KINDS, kinetix_fidelity.MARKS) == (fidelity.KINDS, fidelity.MARKS)


def test_help_runs(capsys):
    with pytest.raises(SystemExit) as done:
        kinetix_fidelity.parse_args(["--help"])
    assert done.value.code == 0 and "--levels" in capsys.readouterr().out


def test_sequences_and_drift_on_made_up_runs():
    seqs = action_sequences("cartpole_thrust", ["zero", "random"], steps=8, count=3, seed=1)
    assert seqs["zero"].shape == (1, 8, 6) and seqs["random"].shape == (3, 8, 6)
    assert (seqs["random"][..., 4:] >= 0).all() and np.array_equal(
        seqs["random"], action_sequences("cartpole_thrust", ["random"], steps=8, count=3, seed=1)["random"])
    held = action_sequences("catapult", ["held"], steps=5, count=3)["held"]
    assert (np.abs(held[..., :4]) == 1).all() and (held == held[:, :1]).all() and set(held[..., 4:].flat) <= {0, 1}
    with pytest.raises(ValueError, match="'recorded' kind needs"):
        action_sequences("cartpole_thrust", ["recorded"])
    position = np.zeros((2, 9, 1, 2))
    moved = position.copy()
    moved[:, :, 0, 0] = np.arange(9)
    angle = np.full((2, 9, 1), np.pi - 0.05)
    run = {"position": {"port": moved, "reference": position},
           "angle": {"port": angle, "reference": -angle}}  # 0.1 rad apart across the wrap
    table = drift(run, np.array([8, 4]), (2, 6))
    assert table["2"]["position_max"] == 2.0 and table["6"]["position_mean"] == 6.0
    assert table["2"]["angle_max"] == pytest.approx(0.1)


def test_reported_poses_are_at_the_end_of_the_physics_step():
    """jax2d integrates positions last: a body falling from rest has moved g dt^2 after one step."""
    sim = SceneBatch("hard_lunar_lander", 1)
    y0 = sim.get_state()[0, 0, 1]
    sim.step(np.zeros((1, 6)), substeps=1)
    assert sim.get_state()[0, 0, 1] - y0 == pytest.approx(-9.81 / 3600, rel=1e-6)


@pytest.mark.slow
@needs_reference
def test_port_follows_the_reference_on_hard_lunar_lander(tmp_path):
    kinetix_fidelity.main(["--levels", "hard_lunar_lander", "--kinds", "zero", "--steps", "60",
                           "--marks", "5", "25", "--out", str(tmp_path), "--tag", "t"])
    result = json.loads((tmp_path / "t.json").read_text())["levels"]["hard_lunar_lander"]["zero"]
    # the lander falls freely for its first steps: the port reports jax2d's poses (before the
    # end-of-step fix it lagged 10 g dt^2 = 0.027 m behind after 5 control steps)
    assert result["drift"]["5"]["position_max"] < 1e-4
    # it dies on the red floor in the same control step (before the first-touch reward rule the
    # port forgot a touch that lasted one substep only and died a step later)
    assert result["ends"][0]["port"] == result["ends"][0]["reference"] == [25, "death"]


@pytest.mark.parametrize("script, argv, message", [
    ("kinetix_observation_gap", ["cartpole_thrust", "--action", "1,2"],
     "argument --action: expected 6 comma-separated numbers, got '1,2'"),
    ("kinetix_observation_gap", ["cartpole_thrust", "--action", "a,b,c,d,e,f"],
     "expected 6 comma-separated numbers, got 'a,b,c,d,e,f'"),
    ("kinetix_observation_gap", ["cartpole_thrust", "--body", "9"], "--body: 9 is not a body of cartpole_thrust (0..8)"),
    ("kinetix_motor_law_probe", ["cartpole_thrust", "--action", "1,0,0,0,0,0"], "cartpole_thrust has no motors"),
    ("kinetix_motor_law_probe", ["car_launch", "--action", "1"],
     "argument --action: expected 6 comma-separated numbers, got '1'"),
    ("kinetix_motor_law_probe", ["car_launch"], "give --action A (6 comma-separated numbers) or --drift"),
])
def test_probes_reject_bad_input(script, argv, message, capsys):
    with pytest.raises(SystemExit) as refused:
        load_script(script).main(argv)
    assert message in f"{refused.value.code} {capsys.readouterr().err}"


def test_overshooting_motors_land_where_the_kick_would():
    """The probe's variant sets each motor to where Kinetix's capped kick would take the relative spin
    (past the target when the kick is larger than the error), the port's own motor to the target."""
    probe = load_script("kinetix_motor_law_probe")
    action = np.zeros((1, 6))
    action[0, :2] = (0.5, -0.5)
    port, overshooting = SceneBatch("mjc_swimmer"), probe.OvershootingMotors("mjc_swimmer")
    port.step(action, substeps=1)
    overshooting.step(action, substeps=1)
    targets = [m.target_speed * action[0, m.binding] for m in port.plan.motors]
    mine = probe.relative_spins(port.plan, port.get_state())
    kicked = probe.relative_spins(port.plan, overshooting.get_state())
    assert np.allclose(mine, targets, atol=0.5)  # the port's motor stops at its target
    # from rest a power-3 kick of 900 * 3 * dt * tanh(0.9) = 32 rad/s goes 23 rad/s past the target of 9
    assert all(abs(k) > 3 * abs(t) and np.sign(k) == np.sign(t) for k, t in zip(kicked, targets)), kicked


@pytest.mark.slow
@needs_reference
def test_thrust_moves_the_cart_as_in_the_reference(capsys):
    """One control step of full thrust from rest: the port's observation equals the reference's to
    1e-4 (before fix 6 the cart was 8.9 mm ahead, the thrust's impulse entering a position update early)."""
    load_script("kinetix_observation_gap").main(["cartpole_thrust", "--action", "0,0,0,0,1,0", "--marks", "1"])
    line = next(row for row in capsys.readouterr().out.splitlines() if row.startswith("step   1"))
    gaps = [float(v) for v in re.findall(r" (\d+\.\d+) \(", line)]
    assert len(gaps) == 7 and max(gaps) < 1e-4, line


@pytest.mark.slow
@needs_reference
def test_welded_arm_moves_as_in_the_reference(capsys):
    """Two control steps of full arm motor from rest on catcher_v3: the port's observation equals the
    reference's to 0.03 (before fixes 7 and 8 the arm spun 1.8 rad/s faster and started 0.14 m low)."""
    load_script("kinetix_observation_gap").main(["catcher_v3", "--action", "1,0,0,0,0,0", "--marks", "1", "2"])
    for line in (row for row in capsys.readouterr().out.splitlines() if row.startswith("step")):
        gaps = [float(v) for v in re.findall(r" (\d+\.\d+) \(", line)]
        assert len(gaps) == 7 and max(gaps) < 0.03, line


@pytest.mark.slow
@needs_reference
def test_port_follows_the_reference_when_motors_hold_their_limits():
    """Held actions push mjc_swimmer's joints into their limits: the swimmer then lies still in both
    (before fix 5 the port's fade at a stale pose made it hop, 0.16 m off the reference by step 100)."""
    from rapac_rl.envs.kinetix.fidelity import compare_level

    seqs = action_sequences("mjc_swimmer", ["held"], steps=100, count=4)
    result = compare_level("mjc_swimmer", seqs, marks=(100,))["held"]
    assert result["drift"]["100"]["position_max"] < 0.06

def test_rigid_state_recovers_merged_bodies_from_their_shapes():
    """The reference reports every shape; welded ones (the lander's legs) make one port body."""
    sim = SceneBatch("hard_lunar_lander", 2)
    rng = np.random.default_rng(0)
    for _ in range(20):
        sim.step(execute_action(rng.uniform(-1, 1, size=(2, 6))))
    state = sim.get_state()
    poses = body_poses(sim.plan, state)
    shapes = {"position": poses["position"], "rotation": poses["angle"], "velocity": poses["velocity"],
              "angular_velocity": poses["angular_velocity"]}
    recovered = rigid_state(sim.plan, shapes)
    assert sim.plan.num_dynamic < len(sim.plan.dynamic_shapes)
    np.testing.assert_allclose(recovered[..., [0, 1, 3, 4, 5]], state[..., [0, 1, 3, 4, 5]], atol=1e-9)
    np.testing.assert_allclose(np.cos(recovered[..., 2] - state[..., 2]), 1.0, atol=1e-12)


@pytest.mark.parametrize("argv, message", [
    (["--methods", "nope"], "--methods nope: not Kinetix methods"),
    (["--delays", "0-9"], "--delays [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]: each must be <= K = 4"),
    (["--levels", "moon"], "argument --levels: invalid choice: 'moon'"),
])
def test_reference_eval_argument_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as refused:
        kinetix_reference_eval.parse_args(argv)
    err = capsys.readouterr().err
    assert refused.value.code == 2 and message in err


@pytest.mark.slow
@needs_reference
def test_reference_env_runs_a_delayed_policy_with_the_ports_specs():
    from torchrl.envs.utils import check_env_specs

    env = ReferenceKinetixEnv("cartpole_thrust", num_envs=2, seed=0, action_noise=0.0)
    check_env_specs(env)
    rollout = env.rollout(60, lambda td: td.set("action", torch.zeros(2, 6)), break_when_any_done=False)
    # zero actions: the pole falls onto the red floor at step 50, as in the port (results/kinetix_fidelity)
    ends = rollout["next", "terminated"][..., 0].nonzero()[:, 1].tolist()
    assert ends == [49, 49] and not rollout["next", "success"].any()
    env.close()


def test_reference_eval_resumes_the_cells_it_has(tmp_path, monkeypatch, capsys):
    """A second run keeps the cells of the same checkpoints and settings, and runs a changed one again."""
    import rapac_rl.envs.kinetix.reference as reference
    import rapac_rl.rollouts as rollouts
    from rapac_rl.rollouts import EpisodeRecord

    runs = []

    def fake_episodes(create, actor, episodes, *, seed, description):
        runs.append(description)
        return [EpisodeRecord(i, 0, i % 2 == 0, 0.0, 10, 0) for i in range(episodes)]

    monkeypatch.setattr(reference, "reference_available", lambda: True)
    monkeypatch.setattr(rollouts, "collect_episodes", fake_episodes)
    argv = ["--methods", "naive", "--delays", "0,1", "--episodes", "4", "--out", str(tmp_path), "--tag", "t"]
    kinetix_reference_eval.main(argv)
    assert len(runs) == 4
    kinetix_reference_eval.main(argv[:3] + ["0-2"] + argv[4:])
    assert runs[4:] == ["cartpole_thrust naive d=2 port", "cartpole_thrust naive d=2 reference"]
    stored = json.loads((tmp_path / "t.json").read_text())
    cell = stored["levels"]["cartpole_thrust"]["naive"]["reference/1"]
    assert cell["success_rate"] == 0.5 and cell["identity"]["checkpoints"]
    cell["identity"]["protocol"] -= 1  # as if an older port had run it
    (tmp_path / "t.json").write_text(json.dumps(stored))
    kinetix_reference_eval.main(argv)
    assert runs[6:] == ["cartpole_thrust naive d=1 port", "cartpole_thrust naive d=1 reference"]
    kinetix_reference_eval.main(argv[:1] + ["rapac"] + argv[2:])  # another method: naive's cells stay
    stored = json.loads((tmp_path / "t.json").read_text())["levels"]["cartpole_thrust"]
    assert sorted(stored) == ["naive", "rapac"] and len(stored["naive"]) == 6
    with pytest.raises(SystemExit, match="--episodes 8 \\(it has 4\\)"):
        kinetix_reference_eval.main(argv[:5] + ["8"] + argv[6:])
