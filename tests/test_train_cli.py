"""python -m rapac_rl.train: fast help, a few steps of each kind, checkpoints, logs, resuming."""

import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.baselines import A2C2Actor
from rapac_rl.data.task_demos import load_task_demos, with_actions
from rapac_rl.methods import load_actor
from rapac_rl.policies import FlowActor, Normalizer, RAPACActor, read_checkpoint
from rapac_rl.train import main
from synthetic_demos import write_synthetic_demos

TASK = "kinetix/cartpole_thrust"


def common(demos, out, steps, *extra):
    return ["--task", TASK, "--demos", demos, "--out", str(out), "--steps", str(steps), "--batch-size", "16",
            "--save-every", "2", "--log-every", "1", "--no-progress", *extra]


def test_help_is_fast_and_imports_no_torch():
    code = "import sys, rapac_rl.cli.train as t; t.build_parser(); print('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
    out = subprocess.run([sys.executable, "-m", "rapac_rl.train", "--help"], capture_output=True, text=True, check=True)
    assert "--variant" in out.stdout and "--base" in out.stdout


def test_train_resume_and_every_kind(tmp_path, capsys):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    assert main(["base", *common(demos, tmp_path / "base", 4)]) == 0
    assert read_checkpoint(tmp_path / "base" / "latest.pt")["train"]["step"] == 4
    assert main(["base", *common(demos, tmp_path / "base", 6)]) == 0  # resumes at step 4
    assert "resuming from" in capsys.readouterr().out
    assert main(["base", *common(demos, tmp_path / "straight", 6)]) == 0
    resumed = read_checkpoint(tmp_path / "base" / "final.pt")
    straight = read_checkpoint(tmp_path / "straight" / "final.pt")
    assert resumed["train"]["step"] == 6
    assert all(torch.equal(v, straight["state"][k]) for k, v in resumed["state"].items())
    assert (tmp_path / "base" / "base" / "scalars" / "loss.csv").read_text().count("\n") == 6
    assert isinstance(load_actor(tmp_path / "base" / "final.pt", task=TASK), FlowActor)
    # a finished run run again leaves its final.pt as it is, byte for byte (results cells name its hash),
    # even where the arguments saved with it differ (here --log-every; a new command option does the same)
    written = (tmp_path / "base" / "final.pt").read_bytes()
    assert main(["base", *common(demos, tmp_path / "base", 6), "--log-every", "3"]) == 0
    assert "already trained to step 6; left as it is" in capsys.readouterr().out
    assert (tmp_path / "base" / "final.pt").read_bytes() == written

    base = str(tmp_path / "base" / "final.pt")
    assert main(["rapac", *common(demos, tmp_path / "rapac", 3, "--base", base, "--variant", "full")]) == 0
    assert "trainable" in capsys.readouterr().out
    assert isinstance(load_actor(tmp_path / "rapac" / "final.pt"), RAPACActor)
    assert main(["rapac", *common(demos, tmp_path / "rapac", 5, "--base", base, "--variant", "full")]) == 0
    assert read_checkpoint(tmp_path / "rapac" / "final.pt")["train"]["step"] == 5
    assert main(["a2c2", *common(demos, tmp_path / "a2c2", 3, "--base", base)]) == 0
    assert isinstance(load_actor(tmp_path / "a2c2" / "final.pt"), A2C2Actor)


def test_action_key_chooses_the_cloned_actions(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4, planned_offset=0.25)
    fitted = {}
    for key in ("action", "planned_action"):
        assert main(["base", *common(demos, tmp_path / key, 1, "--action-key", key)]) == 0
        fitted[key] = read_checkpoint(tmp_path / key / "final.pt")["state"]["action_norm.loc"]
    assert torch.allclose(fitted["planned_action"] - fitted["action"], torch.full((6,), 0.25))
    with pytest.raises(SystemExit, match="was trained with --action-key planned_action, not action"):
        main(["base", *common(demos, tmp_path / "planned_action", 2)])
    executed_only = TensorDict(observation=torch.zeros(3, 2), action=torch.zeros(3, 6), batch_size=[3])
    with pytest.raises(ValueError, match="no 'planned_action' entry to train on"):
        with_actions(executed_only, "planned_action")


def test_episodes_trains_on_the_first_episodes_only(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    assert main(["base", *common(demos, tmp_path / "two", 1, "--episodes", "2")]) == 0
    assert main(["base", *common(demos, tmp_path / "all", 1)]) == 0
    two, every = (load_actor(tmp_path / d / "final.pt", task=TASK).policy.obs_norm for d in ("two", "all"))
    steps, _ = load_task_demos(demos)
    expected = Normalizer(two.size, two.mode).fit(steps["observation"][steps["episode"] < 2])
    assert torch.allclose(two.loc, expected.loc) and not torch.allclose(two.loc, every.loc)
    with pytest.raises(SystemExit, match="was trained with --episodes 2, not None"):
        main(["base", *common(demos, tmp_path / "two", 2)])
    with pytest.raises(SystemExit, match="asked for the first 5 episodes, but these demonstrations hold 4"):
        main(["base", *common(demos, tmp_path / "five", 1, "--episodes", "5")])


def test_successful_only_trains_on_the_episodes_that_succeed(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4, failed=(1, 2))
    assert main(["base", *common(demos, tmp_path / "kept", 1, "--successful-only")]) == 0
    kept = load_actor(tmp_path / "kept" / "final.pt", task=TASK).policy.obs_norm
    steps, _ = load_task_demos(demos)
    expected = Normalizer(kept.size, kept.mode).fit(steps["observation"][torch.isin(steps["episode"], torch.tensor([0, 3]))])
    assert torch.allclose(kept.loc, expected.loc)
    with pytest.raises(SystemExit, match="was trained with --successful-only True, not False"):
        main(["base", *common(demos, tmp_path / "kept", 2)])
    none = write_synthetic_demos(tmp_path / "failures", episodes=2, failed=(0, 1))
    with pytest.raises(SystemExit, match="none of these demonstrations' 2 episodes ends in success"):
        main(["base", *common(none, tmp_path / "none", 1, "--successful-only")])


def test_a2c2_noise_scale_is_the_tasks_unless_given_and_resuming_keeps_it(tmp_path, capsys):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    with pytest.raises(SystemExit) as refused:
        main(["base", *common(demos, tmp_path / "base", 1, "--noise-scale", "0.5")])
    assert refused.value.code == 2 and "--noise-scale applies to a2c2 training" in capsys.readouterr().err
    assert main(["base", *common(demos, tmp_path / "base", 1)]) == 0
    base = str(tmp_path / "base" / "final.pt")
    assert main(["a2c2", *common(demos, tmp_path / "a2c2", 1, "--base", base)]) == 0
    assert "noise scale 1.0" in capsys.readouterr().out
    assert read_checkpoint(tmp_path / "a2c2" / "final.pt")["train"]["args"]["noise_scale"] == 1.0
    assert load_actor(tmp_path / "a2c2" / "final.pt").train_args["noise_scale"] == 1.0
    with pytest.raises(SystemExit, match="was trained with --noise-scale 1.0, not 0.0"):
        main(["a2c2", *common(demos, tmp_path / "a2c2", 2, "--base", base, "--noise-scale", "0")])


def test_mismatched_resume_and_demos_are_refused(tmp_path):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    assert main(["base", *common(demos, tmp_path / "base", 2)]) == 0
    with pytest.raises(SystemExit, match="was trained with"):
        main(["base", *common(demos, tmp_path / "base", 4, "--size", "paper")])
    with pytest.raises(SystemExit, match="demonstrations of 'kinetix/cartpole_thrust', not of --task 'kinetix/catapult'"):
        main(["base", *common(demos, tmp_path / "other", 2), "--task", "kinetix/catapult"])
    with pytest.raises(SystemExit) as refused:
        main(["rapac", *common(demos, tmp_path / "rapac", 2)])  # no --base
    assert refused.value.code == 2
    assert main(["base", *common(demos, tmp_path / "longer", 3)]) == 0
    for method in ("rapac", "a2c2"):
        assert main([method, *common(demos, tmp_path / method, 2, "--base", str(tmp_path / "base" / "final.pt"))]) == 0
        with pytest.raises(SystemExit, match=f"was trained on the base {tmp_path / 'base' / 'final.pt'}"):
            main([method, *common(demos, tmp_path / method, 4, "--base", str(tmp_path / "longer" / "final.pt"))])


def test_the_medium_sizes_train_for_both_policies(tmp_path, capsys):
    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    assert main(["base", *common(demos, tmp_path / "medium", 2, "--size", "medium")]) == 0
    assert "flow mixer 'medium', " in capsys.readouterr().out
    assert read_checkpoint(tmp_path / "medium" / "final.pt")["spec"]["net"]["channels"] == 128
    assert main(["base", *common(demos, tmp_path / "dit", 2, "--size", "medium", "--policy", "dit")]) == 0
    assert "diffusion transformer 'medium' (DDIM, 10 steps), " in capsys.readouterr().out
    net = read_checkpoint(tmp_path / "dit" / "final.pt")["spec"]["net"]
    assert (net["n_layer"], net["n_emb"]) == (6, 192)


def test_init_continues_a_base_from_its_exported_weights(tmp_path, capsys):
    from rapac_rl.export import export_checkpoint

    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    assert main(["base", *common(demos, tmp_path / "base", 3)]) == 0
    exported = export_checkpoint(tmp_path / "base" / "final.pt", tmp_path / "half.pt", half=True)
    start = read_checkpoint(exported)
    assert main(["base", *common(demos, tmp_path / "still", 1, "--init", str(exported), "--lr", "0")]) == 0
    assert "starting from the weights of" in capsys.readouterr().out
    still = read_checkpoint(tmp_path / "still" / "final.pt")
    assert all(torch.equal(v, start["state"][k].float()) for k, v in still["state"].items())
    assert still["train"]["init"] == {"path": str(exported), "hash": start["hash"]}
    assert read_checkpoint(export_checkpoint(tmp_path / "still" / "final.pt", tmp_path / "again.pt"))["train"][
        "init"]["hash"] == start["hash"]
    assert main(["base", *common(demos, tmp_path / "moved", 2, "--init", str(exported))]) == 0
    moved = read_checkpoint(tmp_path / "moved" / "final.pt")["state"]
    assert any(not torch.equal(v, start["state"][k].float()) for k, v in moved.items())

    with pytest.raises(SystemExit, match="--init .* is a base of"):
        main(["base", *common(demos, tmp_path / "paper", 1, "--init", str(exported), "--size", "paper")])
    with pytest.raises(SystemExit, match="--init .*missing.pt: no such file"):
        main(["base", *common(demos, tmp_path / "none", 1, "--init", str(tmp_path / "missing.pt"))])
    with pytest.raises(SystemExit) as refused:
        main(["rapac", *common(demos, tmp_path / "rapac", 1, "--base", str(exported), "--init", str(exported))])
    assert refused.value.code == 2
    assert "--init applies to base training" in capsys.readouterr().err


def test_learning_rate_warms_up_then_follows_its_schedule():
    from rapac_rl.cli.train import learning_rate

    assert learning_rate(0, 1.0, 4, 12, "cosine") == 0.25 and learning_rate(3, 1.0, 4, 12, "cosine") == 1.0
    assert learning_rate(4, 1.0, 4, 12, "cosine") == 1.0
    assert learning_rate(8, 1.0, 4, 12, "cosine") == pytest.approx(0.5)
    assert learning_rate(12, 1.0, 4, 12, "cosine") == pytest.approx(0.0)
    assert learning_rate(11, 1.0, 0, 12, "constant") == 1.0
