"""The fidelity comparison against the original Kinetix: its command's argument errors (fast)
and, where the reference venv is installed, the comparison itself on one level (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rapac_rl.cli import kinetix_fidelity
from rapac_rl.envs.kinetix.batch import SceneBatch
from rapac_rl.envs.kinetix.fidelity import action_sequences, drift
from rapac_rl.envs.kinetix.reference import SETUP_HINT, reference_available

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


def test_help_runs(capsys):
    with pytest.raises(SystemExit) as done:
        kinetix_fidelity.parse_args(["--help"])
    assert done.value.code == 0 and "--levels" in capsys.readouterr().out


def test_sequences_and_drift_on_made_up_runs():
    seqs = action_sequences("cartpole_thrust", ["zero", "random"], steps=8, count=3, seed=1)
    assert seqs["zero"].shape == (1, 8, 6) and seqs["random"].shape == (3, 8, 6)
    assert (seqs["random"][..., 4:] >= 0).all() and np.array_equal(
        seqs["random"], action_sequences("cartpole_thrust", ["random"], steps=8, count=3, seed=1)["random"])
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
