"""scripts/a2c2_residuals.py: measures a trained head on the demos and writes a zeroed-head copy."""

import os
import subprocess
import sys
from pathlib import Path

import torch

from rapac_rl.methods import load_actor
from rapac_rl.train import main
from synthetic_demos import write_synthetic_demos

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "a2c2_residuals.py"
ENV = os.environ | {"PYTHONPATH": str(ROOT)}  # this checkout's rapac_rl, not another installed one


def test_reports_the_residual_and_zeroes_a_copy_of_the_head(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    seed_dir = tmp_path / "checkpoints" / "kinetix_cartpole_thrust" / "seed0"
    common = ["--task", "kinetix/cartpole_thrust", "--demos", demos, "--steps", "3", "--batch-size", "16",
              "--no-progress"]
    assert main(["base", *common, "--out", str(seed_dir / "base")]) == 0
    assert main(["a2c2", *common, "--out", str(seed_dir / "a2c2"), "--base", str(seed_dir / "base" / "final.pt")]) == 0
    trained = seed_dir / "a2c2" / "final.pt"
    out = subprocess.run([sys.executable, str(SCRIPT), str(trained), "--demos", demos, "--episodes", "2",
                          "--scaled-head", str(tmp_path / "zero")], capture_output=True, text=True, check=True,
                         env=ENV).stdout
    assert "from 2 episodes" in out and "residual std" in out and "MSE head" in out

    zeroed = load_actor(tmp_path / "zero" / "kinetix_cartpole_thrust" / "seed0" / "a2c2" / "final.pt")
    original = load_actor(trained)
    obs, action = torch.randn(5, zeroed.head.config.obs_dim), torch.randn(5, zeroed.head.config.action_dim)
    index = torch.zeros(5, 1, dtype=torch.long)
    assert not torch.equal(original.head(obs, action, index), torch.zeros(5, zeroed.head.config.action_dim))
    assert torch.equal(zeroed.head(obs, action, index), torch.zeros(5, zeroed.head.config.action_dim))


def test_scaled_head_refuses_a_checkpoint_outside_a_seed_folder(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    common = ["--task", "kinetix/cartpole_thrust", "--demos", demos, "--steps", "2", "--batch-size", "16",
              "--no-progress"]
    assert main(["base", *common, "--out", str(tmp_path / "loose" / "base")]) == 0
    assert main(["a2c2", *common, "--out", str(tmp_path / "loose" / "a2c2"),
                 "--base", str(tmp_path / "loose" / "base" / "final.pt")]) == 0
    run = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "loose" / "a2c2" / "final.pt"), "--demos", demos,
                          "--scaled-head", str(tmp_path / "out")], capture_output=True, text=True, env=ENV)
    assert run.returncode == 2 and "seed folder is 'loose'" in run.stderr
    assert not (tmp_path / "out").exists()
