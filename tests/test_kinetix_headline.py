"""The 12-level headline: which cells it reads, how it combines seeds, the targets it checks; and the recipe script."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from rapac_rl.cli.kinetix_headline import Cell, level_records, main, summarize_level, targets
from rapac_rl.policies.checkpoint import file_hash
from rapac_rl.profiles import KINETIX
from rapac_rl.results import PROTOCOL

ROOT = Path(__file__).resolve().parents[1]


def record(level: str, method: str, delay: int, seed: int, rate: float, base: str, **changed) -> dict:
    cell = {"task": f"kinetix/{level}", "method": method, "delay": delay, "seed": seed, "episodes": 100,
            "horizon": KINETIX.horizon, "execute": KINETIX.execute, "action_noise": KINETIX.action_noise,
            "noise_scale": KINETIX.noise_scale, "num_envs": 25, "workers": 1, "protocol": PROTOCOL,
            "checkpoints": {f"pretrained/kinetix_{level}/seed{seed}/base/final.pt": base}, "sampler": None,
            "estimator": None, "remote": None, "control_hz": None, "success_rate": rate}
    return cell | changed


def committed_base(pretrained: Path, level: str, seed: int) -> str:
    path = pretrained / f"kinetix_{level}" / f"seed{seed}" / "base" / "final.pt"
    path.parent.mkdir(parents=True)
    path.write_bytes(f"{level} {seed}".encode())
    return file_hash(path)


def test_a_seed_shows_its_committed_base_else_the_last_written_and_seed_0_needs_one(tmp_path):
    committed = committed_base(tmp_path, "grasp_easy", 0)
    records = [
        record("grasp_easy", "naive", 0, 0, 0.9, committed),
        record("grasp_easy", "naive", 0, 0, 0.1, "old"),  # written after, but not the committed base
        record("grasp_easy", "naive", 0, 1, 0.2, "first"),
        record("grasp_easy", "naive", 0, 1, 0.7, "second"),
        record("grasp_easy", "naive", 0, 2, 0.0, "any", noise_scale=0.0),  # another protocol's variant
        record("grasp_easy", "naive", 0, 2, 0.0, "any", episodes=50),
        record("grasp_easy", "rtc-hard", 0, 2, 0.0, "any"),
    ]
    chosen, notes = level_records(records, "kinetix/grasp_easy", 100, tmp_path)
    assert sorted((r["seed"], r["success_rate"]) for r in chosen) == [(0, 0.9), (1, 0.7)]
    assert notes == ["seed 0 has cells of 2 bases: shown, the committed one",
                     "seed 1 has cells of 2 bases: shown, the one written last"]
    cell = summarize_level(chosen)[("naive", 0)]
    binomial_sq, spread_sq = 0.8 * 0.2 / 200, (0.2**2 / 2) / 2  # stdev of (0.9, 0.7) is 0.2 / sqrt(2)
    assert (cell.mean, cell.seeds) == (pytest.approx(0.8), 2) and cell.se == pytest.approx(
        math.sqrt(binomial_sq + spread_sq))

    retired, notes = level_records([record("catapult", "naive", 0, 0, 0.5, "gone")], "kinetix/catapult", 100, tmp_path)
    assert retired == [] and notes[0].startswith("seed 0's cells are left out: its base is not committed")


def test_a_protocol_counts_the_older_cells_it_gives_the_same_numbers(tmp_path):
    """Protocol 4 (the motors' fade) changed catapult, and no protocol since has changed car_launch:
    their protocol-3 cells show at the current protocol on car_launch only, and --protocol 3 shows both."""
    shown = {}
    for level in ("catapult", "car_launch"):
        base = committed_base(tmp_path, level, 0)
        rows = [record(level, "naive", 0, 0, 0.5, base, protocol=3), record(level, "naive", 0, 0, 0.6, base, protocol=2)]
        shown[level] = [[r["success_rate"] for r in level_records(rows, f"kinetix/{level}", 100, tmp_path, p)[0]]
                        for p in (None, 3)]
    assert shown == {"catapult": [[], [0.5]], "car_launch": [[0.5], [0.5]]}


def levels(rapac0: float, rapac4: float, naive0: float = 0.9, seeds: int = 3, bypass4: float | None = None) -> dict:
    cells = {("naive", 0): Cell(naive0, 0.03, seeds), ("rapac", 0): Cell(rapac0, 0.03, seeds),
             ("rapac", 4): Cell(rapac4, 0.03, seeds), ("rapac-bypass", 0): Cell(naive0, 0.03, seeds)}
    if bypass4 is not None:
        cells[("rapac-bypass", 4)] = Cell(bypass4, 0.03, seeds)
    return cells


def test_the_targets_are_met_only_where_every_level_meets_them():
    good = {"kinetix/a": levels(0.9, 0.85), "kinetix/b": levels(0.88, 0.8)}
    assert [ok for _, ok, _ in targets(good)] == [True, True, True, True, True]
    # a level 0.04 below Naive delay-free (more than one standard error) that keeps 0.5 / 0.86 at d = 4
    weak = good | {"kinetix/c": levels(0.86, 0.5, seeds=1)}
    met = {what: (ok, figures) for what, ok, figures in targets(weak)}
    assert met["RAPAC-DP >= Naive at d=0 within one SE on every level"] == (False, "below on: c")
    assert met["RAPAC-DP keeps >= 80% of d=0 at d=4 where Naive d=0 > 0.5"] == (False, "less on: c")
    assert met["3 training seeds on every level"] == (False, "fewer on: c (1)")
    assert met["Naive d=0 mean >= 0.80"] == (True, "0.900 over 3 of 3 levels")
    # with a level still missing its cells a target that holds so far is open, one that fails is not met
    missing = good | {"kinetix/d": {}}
    assert [ok for _, ok, _ in targets(missing)][:4] == [None, None, None, None]
    assert targets(weak | {"kinetix/d": {}})[2][1] is False
    # the bypass stands for RAPAC-DP when asked: equal to Naive at d = 0 by construction
    bypassed = {"kinetix/c": levels(0.5, 0.3, bypass4=0.85)}
    assert [ok for _, ok, _ in targets(bypassed, "rapac-bypass")][2:4] == [True, True]
    assert [ok for _, ok, _ in targets(bypassed)][2:4] == [False, False]


def test_the_headline_reads_each_level_from_its_recipes_results(tmp_path, capsys):
    assert (KINETIX.demonstrator_for("kinetix/grasp_easy"), KINETIX.demonstrator_for("kinetix/catapult")) == \
        ("teacher", "expert")
    pretrained = tmp_path / "pretrained"
    teacher_base, expert_base = committed_base(pretrained, "grasp_easy", 0), committed_base(pretrained, "catapult", 0)
    for folder, rows in (("teacher", [record("grasp_easy", "naive", 0, 0, 0.97, teacher_base)]),
                         ("expert", [record("catapult", "naive", 0, 0, 0.67, expert_base),
                                     record("grasp_easy", "naive", 0, 0, 0.10, teacher_base)])):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "results.json").write_text(json.dumps(rows))
    assert main(["--levels", "grasp_easy", "catapult", "--teacher-results", str(tmp_path / "teacher"),
                 "--expert-results", str(tmp_path / "expert"), "--pretrained", str(pretrained)]) == 0
    out = capsys.readouterr().out
    assert "| grasp_easy | teacher | 1 | 0.97 [0.017] | - |" in out
    assert "| catapult | expert | 1 | 0.67 [0.047] | - |" in out
    assert "| mean (levels) | | | 0.820 (2) | - |" in out
    assert "- Naive d=0 mean >= 0.80: open (nan over 0 of 2 levels)" in out


def test_the_recipe_script_runs_the_script_of_the_levels_demonstrator(tmp_path):
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    shutil.copy(ROOT / "scripts" / "kinetix_recipe.sh", scripts)
    for name in ("kinetix_teacher.sh", "kinetix_protocol3.sh"):
        (scripts / name).write_text(f'#!/usr/bin/env bash\necho "{name} $*"\n')
        (scripts / name).chmod(0o755)
    env = os.environ | {"PYTHONPATH": str(ROOT)}

    def run(*argv: str) -> str:
        done = subprocess.run([str(scripts / "kinetix_recipe.sh"), *argv], env=env, capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    assert run("grasp_easy", "1", "2") == "kinetix_teacher.sh grasp_easy 1 2"
    assert run("catapult") == "kinetix_protocol3.sh catapult"
    assert run("--help").startswith("usage: scripts/kinetix_recipe.sh LEVEL [SEED ...]")


def test_the_targets_take_the_method_named_by_rapac(tmp_path, capsys):
    pretrained = tmp_path / "pretrained"
    base = committed_base(pretrained, "catapult", 0)
    rows = [record("catapult", "naive", 0, 0, 0.70, base), record("catapult", "rapac", 0, 0, 0.50, base),
            record("catapult", "rapac", 4, 0, 0.60, base), record("catapult", "rapac-bypass-d0", 0, 0, 0.70, base),
            record("catapult", "rapac-bypass-d0", 4, 0, 0.50, base)]
    (tmp_path / "expert").mkdir()
    (tmp_path / "expert" / "results.json").write_text(json.dumps(rows))
    common = ["--levels", "catapult", "--expert-results", str(tmp_path / "expert"), "--pretrained", str(pretrained)]
    assert main(common) == 0
    out = capsys.readouterr().out
    assert "within one SE on every level: NOT met (below on: catapult)" in out
    assert "| catapult | expert | 1 |" in out
    rows.append(record("catapult", "naive", 0, 1, 0.70, base))  # a second seed with only its first cell
    (tmp_path / "expert" / "results.json").write_text(json.dumps(rows))
    assert main(common) == 0
    assert "| catapult | expert | 1-2 |" in capsys.readouterr().out
    assert main([*common, "--rapac", "rapac-bypass-d0"]) == 0
    out = capsys.readouterr().out
    assert "targets, with rapac-bypass-d0 as RAPAC-DP:" in out
    assert "within one SE on every level: met (below on: none)" in out
    assert "RAPAC-DP keeps >= 80% of d=0 at d=4 where Naive d=0 > 0.5: NOT met (less on: catapult)" in out
