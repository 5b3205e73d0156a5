"""``python -m rapac_rl.estimation_eval``: cells per estimator, a table with the measured error, resuming."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rapac_rl.cli.estimation_eval import delay_models, heavy_tailed_trace, main


def run(out, *extra):
    return main(["--methods", "naive", "--delay-models", "uniform 1-3", "--estimators", "true +0,true +1",
                 "--episodes", "2", "--num-envs", "2", "--out", str(out), *extra])


def test_sweep_records_the_estimation_error_and_resumes(tmp_path, capsys):
    assert run(tmp_path) == 0
    records = json.loads((tmp_path / "results.json").read_text())
    assert len(records) == 2
    for r in records:
        assert r["delay"] == "UniformDelay(1, 3)" and r["episodes"] == 2 and r["requests"] > 10
        assert 1.5 < r["true_delay_mean"] < 2.5
        if r["estimator"] == "OracleDelay()":
            assert r["estimate_error_mean"] == r["late_fraction"] == r["early_fraction"] == 0
        else:
            # true d in 1..3 plus one step, clipped at d_max = 4: never late, early but where clipped
            assert r["estimator"] == "OracleDelay(bias=1)" and r["late_fraction"] == 0
            assert r["early_fraction"] == pytest.approx(r["estimate_error_mean"])
            assert 0.5 < r["estimate_error_mean"] <= 1
    table = (tmp_path / "table.md").read_text()
    assert "| true +1 |" in table and "naive uniform 1-3" in table and "0% late" in table
    assert (tmp_path / "success_vs_estimation_error.png").stat().st_size > 0
    capsys.readouterr()
    before = (tmp_path / "results.json").read_text()
    assert run(tmp_path) == 0
    assert "2 already in" in capsys.readouterr().out
    assert (tmp_path / "results.json").read_text() == before


def test_trace_condition_has_the_documented_steps():
    trace = delay_models()["trace (heavy tail)"]
    counts = trace.steps.bincount(minlength=5).tolist()
    assert counts == [0, 357, 1259, 296, 88] and trace.max_value == 4
    assert heavy_tailed_trace()[:3] == heavy_tailed_trace()[:3]


def test_bad_arguments_fail_clearly(tmp_path):
    with pytest.raises(SystemExit, match=r"--estimators: unknown \['oracle'\]"):
        run(tmp_path, "--estimators", "oracle")
    with pytest.raises(SystemExit, match=r"unknown method\(s\) \['magic'\]"):
        main(["--methods", "magic", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="--task must be a kinetix/<level>"):
        run(tmp_path, "--task", "gym/Pendulum-v1")


def test_help():
    out = subprocess.run([sys.executable, "-m", "rapac_rl.estimation_eval", "--help"], capture_output=True, text=True,
                         check=True).stdout
    assert "--estimators" in out and "--delay-models" in out and "--backend" in out
    assert "torch" not in subprocess.run(
        [sys.executable, "-c", "import sys, rapac_rl.estimation_eval; print(' '.join(sys.modules))"],
        capture_output=True, text=True, check=True,
    ).stdout.split()
