"""The committed cells of the README's main job come out the same when run again from the shipped checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rapac_rl.cli.eval import main as eval_main

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "eval_default" / "results.json"
NUMBERS = ("episodes", "success_rate", "success_se", "mean_return", "starved_steps")


def numbers(path: Path, methods: set[str], delay: int) -> dict:
    return {r["method"]: {k: r[k] for k in NUMBERS} for r in json.loads(path.read_text())
            if r["method"] in methods and r["delay"] == delay}


@pytest.mark.slow
def test_rapac_and_a2c2_default_cells_reproduce(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the default --checkpoints (pretrained) is relative to the repository
    methods, delay = {"rapac", "a2c2"}, 3
    assert eval_main(["--methods", ",".join(sorted(methods)), "--delays", str(delay), "--out", str(tmp_path)]) == 0
    committed = numbers(COMMITTED, methods, delay)
    assert set(committed) == methods
    assert numbers(tmp_path / "results.json", methods, delay) == committed
