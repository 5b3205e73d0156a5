"""scripts/pathway_fit.py: every method's executed actions against the expert's, offline, on the same noise."""

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

from rapac_rl.train import main as train
from project_scripts import load_script
from synthetic_demos import write_synthetic_demos

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "pathway_fit.py"
ENV = os.environ | {"PYTHONPATH": str(ROOT)}  # this checkout's rapac_rl, not another installed one


def test_executed_entries_follow_the_alignment_and_windows_stay_in_their_episode():
    script = load_script("pathway_fit")
    chunk = torch.arange(8.0).reshape(1, 8, 1).repeat(2, 1, 1)
    delay = torch.tensor([0, 3])
    assert script.executed(chunk, delay, 4, "request").squeeze(-1).tolist() == [[0, 1, 2, 3], [3, 4, 5, 6]]
    assert script.executed(chunk, delay, 4, "response").squeeze(-1).tolist() == [[0, 1, 2, 3], [0, 1, 2, 3]]
    episode = torch.tensor([0] * 6 + [1] * 3 + [2] * 7)
    assert script.window_starts(episode, 2, 3).tolist() == [2, 3, 11, 12, 13]


def test_a_pathway_that_learned_nothing_scores_as_the_base_and_a2c2_is_refused(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    seed = tmp_path / "seed0"
    common = ["--task", "kinetix/cartpole_thrust", "--demos", demos, "--batch-size", "16", "--no-progress"]
    assert train(["base", *common, "--steps", "3", "--out", str(seed / "base")]) == 0
    base = str(seed / "base" / "final.pt")
    # zero-initialised LoRA factors that never move: the adapted base is the base
    assert train(["rapac-lora", *common, "--steps", "2", "--lr", "0", "--base", base, "--out", str(seed / "rapac-lora")]) == 0
    assert train(["rapac", *common, "--steps", "2", "--base", base, "--out", str(seed / "rapac")]) == 0
    assert train(["a2c2", *common, "--steps", "2", "--base", base, "--out", str(seed / "a2c2")]) == 0
    out = tmp_path / "fit.json"
    args = [sys.executable, str(SCRIPT), "--demos", demos, "--checkpoints", str(seed), "--samples", "40", "--batch", "16"]
    run = subprocess.run([*args, "--methods", "rapac,rapac-lora", "--out", str(out)], capture_output=True, text=True,
                         env=ENV, check=True)
    assert "fit: squared error of the 4 executed actions against the expert's" in run.stdout
    table = json.loads(out.read_text())["table"]
    assert table["rapac-lora"] == table["naive"]
    assert table["rapac"]["fit"] != table["naive"]["fit"] and table["rapac"]["switch"] != table["naive"]["switch"]
    assert all(row["mean"] > 0 for kinds in table.values() for rows in kinds.values() for row in rows.values())
    refused = subprocess.run([*args, "--methods", "a2c2"], capture_output=True, text=True, env=ENV)
    assert refused.returncode != 0 and "--methods a2c2: corrects every step" in refused.stderr
