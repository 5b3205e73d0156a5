"""``python -m rapac_rl.eval`` with diffusion-transformer checkpoints: the observation history on the env side."""

from __future__ import annotations

import json

import pytest
import torch

from rapac_rl.eval import main as evaluate
from rapac_rl.methods import MethodContext, methods_for
from rapac_rl.profiles import profile
from rapac_rl.train import main as train
from robomimic_demos import write_tiny_hdf5
from test_eval_learned import random_demos

METHODS = ("naive", "rtc", "a2c2", "rapac")


def train_all(demos: str, task: str, root, *extra) -> None:
    """Two steps of a DiT base, RAPAC and A2C2 in the layout the eval command reads."""
    seed_dir = root / task.replace("/", "_") / "seed0"
    for kind, out, more in (("base", "base", ["--policy", "dit"]), ("rapac", "rapac", []), ("a2c2", "a2c2", [])):
        base = [] if kind == "base" else ["--base", str(seed_dir / "base" / "final.pt")]
        assert train([kind, "--task", task, "--demos", demos, "--out", str(seed_dir / out), "--steps", "2",
                      "--batch-size", "8", "--no-progress", *more, *base, *extra]) == 0


def check_records(out, task, delays, noise):
    records = json.loads((out / "results.json").read_text())
    assert {(r["method"], r["delay"]) for r in records} == {(m, d) for m in METHODS for d in delays}
    assert all(r["task"] == task and r["action_noise"] == noise for r in records)
    return records


def test_dit_methods_run_through_the_executor_with_an_observation_history(tmp_path):
    task = "kinetix/cartpole_thrust"
    train_all(random_demos(tmp_path / "demos", task), task, tmp_path / "checkpoints")
    ctx = MethodContext(task, 0, 8, 4, tmp_path / "checkpoints")
    built = methods_for(task)["a2c2"].build(ctx)
    assert built.actor.in_keys[0] == "observation_history"
    assert [type(t).__name__ for t in built.corrector()] == ["ObservationHistory", "A2C2Correction"]
    torch.manual_seed(0)
    args = ["--task", task, "--methods", ",".join(METHODS), "--delays", "0,3", "--seeds", "0", "--episodes", "2",
            "--num-envs", "2", "--checkpoints", str(tmp_path / "checkpoints"), "--out", str(tmp_path / "eval")]
    assert evaluate(args) == 0
    check_records(tmp_path / "eval", task, (0, 3), 0.1)


@pytest.mark.slow
def test_robomimic_can_eval_from_hdf5_trained_checkpoints(tmp_path):
    task = "robomimic/can"
    train_all(write_tiny_hdf5(tmp_path / "can.hdf5"), task, tmp_path / "checkpoints")
    assert (profile(task).horizon, profile(task).execute) == (16, 8)
    args = ["--task", task, "--methods", ",".join(METHODS), "--delays", "0,7", "--seeds", "0", "--episodes", "1",
            "--num-envs", "2", "--checkpoints", str(tmp_path / "checkpoints"), "--out", str(tmp_path / "eval")]
    assert evaluate(args) == 0
    records = check_records(tmp_path / "eval", task, (0, 7), 0.0)
    assert all(r["horizon"] == 16 and r["execute"] == 8 for r in records)
