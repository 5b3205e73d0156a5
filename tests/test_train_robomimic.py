"""python -m rapac_rl.train on a robomimic-layout HDF5 file: the DiT base with EMA, RAPAC and A2C2 on it."""

import pytest
import torch

from rapac_rl.baselines import A2C2Actor
from rapac_rl.methods import load_actor
from rapac_rl.policies import DiffusionActor, RAPACActor, read_checkpoint
from rapac_rl.train import main
from robomimic_demos import write_tiny_hdf5

TASK = "robomimic/can"


def common(demos, out, steps, *extra):
    return ["--task", TASK, "--demos", demos, "--out", str(out), "--steps", str(steps), "--batch-size", "16",
            "--save-every", "2", "--log-every", "1", "--no-progress", *extra]


def test_dit_base_with_ema_resumes_exactly_and_adapters_train_on_it(tmp_path, capsys):
    demos = write_tiny_hdf5(tmp_path / "can.hdf5")
    assert main(["base", *common(demos, tmp_path / "base", 4)]) == 0
    assert "diffusion transformer 'cpu' (DDIM, 10 steps)" in capsys.readouterr().out
    assert main(["base", *common(demos, tmp_path / "base", 6)]) == 0  # resumes at step 4
    assert main(["base", *common(demos, tmp_path / "straight", 6)]) == 0
    resumed, straight = read_checkpoint(tmp_path / "base" / "final.pt"), read_checkpoint(tmp_path / "straight" / "final.pt")
    assert resumed["train"]["step"] == 6 and resumed["train"]["ema"]["updates"] == 6
    assert all(torch.equal(v, straight["state"][k]) for k, v in resumed["state"].items())
    assert all(torch.equal(a, b) for a, b in zip(resumed["train"]["trained"], straight["train"]["trained"]))
    # the checkpoint holds the averages, not the last trained weights
    averaged = [v for k, v in resumed["state"].items() if not k.endswith(("loc", "scale"))]
    assert any(not torch.equal(a, b) for a, b in zip(averaged, resumed["train"]["trained"]))
    assert resumed["spec"]["family"] == "dit" and resumed["spec"]["net"]["horizon"] == 16
    recipe = {k: resumed["train"]["args"][k] for k in ("lr", "weight_decay", "warmup_steps", "lr_schedule")}
    assert recipe == {"lr": 5e-4, "weight_decay": 1e-3, "warmup_steps": 250, "lr_schedule": "cosine"}  # the profile's
    assert (tmp_path / "base" / "base" / "scalars" / "loss.csv").read_text().count("\n") == 6
    assert isinstance(load_actor(tmp_path / "base" / "final.pt", task=TASK), DiffusionActor)

    base = str(tmp_path / "base" / "final.pt")
    assert main(["rapac", *common(demos, tmp_path / "rapac", 3, "--base", base)]) == 0
    assert "trainable" in capsys.readouterr().out
    rapac = load_actor(tmp_path / "rapac" / "final.pt")
    assert isinstance(rapac, RAPACActor) and rapac.config.max_delay == 7 and rapac.alignment == "response"
    pathway = {k: rapac.train_args[k] for k in ("lr", "weight_decay", "warmup_steps", "lr_schedule", "ema")}
    assert pathway == {"lr": 5e-4, "weight_decay": 1e-3, "warmup_steps": 500, "lr_schedule": "cosine", "ema": True}
    assert main(["rapac", *common(demos, tmp_path / "rapac", 5, "--base", base)]) == 0
    assert read_checkpoint(tmp_path / "rapac" / "final.pt")["train"]["step"] == 5
    assert main(["a2c2", *common(demos, tmp_path / "a2c2", 3, "--base", base)]) == 0
    assert isinstance(load_actor(tmp_path / "a2c2" / "final.pt"), A2C2Actor)


def test_demos_of_another_task_and_a_changed_ema_are_refused(tmp_path):
    demos = write_tiny_hdf5(tmp_path / "can.hdf5")
    with pytest.raises(SystemExit, match="holds demonstrations of 'robomimic/can', not of --task 'robomimic/square'"):
        main(["base", *common(demos, tmp_path / "base", 2), "--task", "robomimic/square"])
    assert main(["base", *common(demos, tmp_path / "base", 2)]) == 0
    with pytest.raises(SystemExit, match="was trained with --ema"):
        main(["base", *common(demos, tmp_path / "base", 4), "--no-ema"])
