"""``python -m rapac_rl.eval``: real delayed rollouts, a results file that resumes, a plot."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rapac_rl.cli.eval import main, parse_int_list, parse_tasks
from rapac_rl.results import PROTOCOL, ResultStore, summarize


def run_eval(out, *extra):
    return main(["--task", "gym/Pendulum-v1", "--delays", "0,4", "--seeds", "0", "--episodes", "4", "--num-envs", "2",
                 "--methods", "naive,pending-aware", "--out", str(out), *extra])


def test_eval_writes_results_and_plot_and_resumes(tmp_path, capsys):
    assert run_eval(tmp_path) == 0
    records = json.loads((tmp_path / "results.json").read_text())
    assert {(r["method"], r["delay"]) for r in records} == {(m, d) for m in ("naive", "pending-aware") for d in (0, 4)}
    for r in records:
        assert r["episodes"] == 4 and r["task"] == "gym/Pendulum-v1" and 0 <= r["success_rate"] <= 1
        assert r["checkpoint"] is None
    assert (tmp_path / "success_vs_delay.png").stat().st_size > 0
    first = capsys.readouterr().out
    assert "Pending-aware" in first and "d=4" in first

    before = (tmp_path / "results.json").read_text()
    assert run_eval(tmp_path) == 0
    assert "4 already in" in capsys.readouterr().out
    assert (tmp_path / "results.json").read_text() == before


def test_stored_only_tables_the_stored_cells_and_runs_none(tmp_path, capsys):
    with pytest.raises(SystemExit, match="none of the 4 cells asked for is stored"):
        run_eval(tmp_path, "--stored-only")
    assert main(["--task", "gym/Pendulum-v1", "--delays", "0", "--seeds", "0", "--episodes", "4", "--num-envs", "2",
                 "--methods", "naive", "--out", str(tmp_path)]) == 0
    before = (tmp_path / "results.json").read_text()
    capsys.readouterr()
    assert run_eval(tmp_path, "--stored-only") == 0
    out = capsys.readouterr().out
    assert "--stored-only: 3 missing cells are not run" in out
    naive = next(line for line in out.splitlines() if "  Naive " in line)
    rate = json.loads(before)[0]["success_rate"]
    assert naive.split()[2] == f"{rate:.3f}" and naive.split()[-1] == "-"
    assert "Pending-aware" not in out  # a method with no stored cell has no row
    assert (tmp_path / "results.json").read_text() == before


def cell(**entries):
    """A full cell identity with the given entries."""
    return {"task": "a", "method": "m", "delay": 0, "seed": 0, "episodes": 10, "horizon": 8, "execute": 4,
            "action_noise": 0.1, "noise_scale": 0.0, "num_envs": 25, "workers": 1, "protocol": PROTOCOL,
            "checkpoints": {}} | entries


def test_result_store_replaces_a_cell_and_summary_averages_tasks_within_seed(tmp_path):
    store = ResultStore(tmp_path / "r.json")
    for task, seed, rate in [("a", 0, 1.0), ("b", 0, 0.0), ("a", 1, 0.5), ("b", 1, 0.5), ("a", 1, 0.7)]:
        store.add(cell(task=task, seed=seed, success_rate=rate))
    assert len(ResultStore(tmp_path / "r.json").records) == 4
    summary = summarize(store.records)
    assert summary[("mean", "m", 0)]["mean"] == pytest.approx((0.5 + 0.6) / 2)
    assert summary[("a", "m", 0)]["seeds"] == 2


def test_a_cell_of_another_checkout_is_reused_on_its_checkpoints_hashes(tmp_path):
    store = ResultStore(tmp_path / "r.json")
    there = {"/elsewhere/pretrained/t/seed0/rapac/../base/final.pt": "b" * 64, "pretrained/t/seed0/rapac/final.pt": "a" * 64}
    store.add(cell(checkpoints=there, success_rate=0.5))
    here = {"pretrained/t/seed0/rapac/final.pt": "a" * 64, "pretrained/t/seed0/base/final.pt": "b" * 64}
    assert store.find(cell(checkpoints=here))["success_rate"] == 0.5
    assert store.find(cell(checkpoints=here | {"pretrained/t/seed0/base/final.pt": "c" * 64})) is None


def test_two_sweeps_sharing_a_store_keep_each_others_records(tmp_path):
    first, second = ResultStore(tmp_path / "r.json"), ResultStore(tmp_path / "r.json")
    first.add(cell(task="a", success_rate=1.0))
    second.add(cell(task="b", success_rate=0.0))
    assert {r["task"] for r in ResultStore(tmp_path / "r.json").records} == {"a", "b"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_bad_arguments_fail_clearly(tmp_path):
    with pytest.raises(SystemExit, match="unknown method"):
        run_eval(tmp_path, "--methods", "rapac")
    with pytest.raises(SystemExit, match=r"--delays must lie in 0..execute=4, got \[5\]"):
        main(["--delays", "5", "--out", str(tmp_path)])
    with pytest.raises(Exception, match="expected non-negative integers"):
        parse_int_list("zero")
    with pytest.raises(SystemExit, match="mixes tasks"):
        main(["--task", "gym/Pendulum-v1,kinetix/catapult", "--out", str(tmp_path)])


def test_task_lists_and_families():
    assert parse_tasks("kinetix/catapult,gym/Pendulum-v1,kinetix/catapult") == ["kinetix/catapult", "gym/Pendulum-v1"]
    levels = parse_tasks("kinetix/all")
    assert len(levels) == 12 and all(t.startswith("kinetix/") for t in levels)
    with pytest.raises(Exception, match="no tasks in family 'nothing/all'"):
        parse_tasks("nothing/all")


def test_help_is_fast_and_complete():
    out = subprocess.run([sys.executable, "-m", "rapac_rl.eval", "--help"], capture_output=True, text=True, check=True)
    assert "--delays" in out.stdout and "--seeds" in out.stdout
    assert "torch" not in subprocess.run(
        [sys.executable, "-c", "import sys, rapac_rl.eval; print(' '.join(sys.modules))"],
        capture_output=True, text=True, check=True,
    ).stdout.split()


def test_ablation_table_averages_within_seed_then_across_seeds():
    from rapac_rl.results import format_ablation_table

    records = [
        {"task": t, "method": m, "delay": d, "seed": s, "episodes": 10, "success_rate": rate}
        for t in ("a", "b") for s in (0, 1) for d in range(4)
        for m, rate in (("naive", 1.0 if d < 2 else 0.0), ("full", 0.5 + 0.1 * s))
    ]
    table = format_ablation_table(records, [("Naive", "naive"), ("+ pending", "full")], [0, 1], [2, 3], [0, 3])
    naive, full = table.splitlines()[1:3]
    assert naive.split()[1:] == ["100.0", "+-", "0.0", "0.0", "+-", "0.0", "50.0", "+-", "0.0", "100.0", "+-", "0.0", "0.0", "+-", "0.0"]
    assert full.split()[2:5] == ["55.0", "+-", "7.1"]


def test_ablation_flag_runs_the_table_rows(tmp_path, capsys):
    assert main(["--task", "gym/Pendulum-v1", "--ablation", "--delays", "0,4", "--seeds", "0", "--episodes", "2", "--num-envs", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Low (0-0)" in out and "+ pending-action sequence" in out


def test_ray_backend_without_ray_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit, match=r"the optional extra \[ray\]: pip install 'rapac-rl\[ray\]'"):
        run_eval(tmp_path, "--backend", "ray")
    with pytest.raises(SystemExit, match="--address auto needs --backend ray"):
        run_eval(tmp_path, "--address", "auto")
