"""``python -m rapac_rl.eval`` on a Kinetix level with (barely) trained checkpoints of every method."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rapac_rl.data.demos import add_chunk, new_metadata
from rapac_rl.envs import make_env
from rapac_rl.eval import main as evaluate
from rapac_rl.train import main as train

TASK, OTHER = "kinetix/cartpole_thrust", "kinetix/hard_lunar_lander"


def random_demos(folder, task=TASK, episodes=4, steps=40):
    """Random-action episodes of the real level, in the demonstrations format."""
    env = make_env(task, num_envs=episodes, seed=0)
    env.set_seed(0)
    data = env.rollout(steps, break_when_any_done=False)
    recorded = {}
    for e in range(episodes):
        done = data["next", "done"][e, :, 0].clone()
        done[-1] = True
        end = int(done.nonzero()[0]) + 1
        recorded[e] = {
            "observation": data["observation"][e, :end].numpy(),
            "action": data["next", "applied_action"][e, :end].numpy(),
            "planned_action": data["action"][e, :end].numpy(),
            "reward": data["next", "reward"][e, :end, 0].numpy(),
            "done": done[:end].numpy(),
            "success": np.zeros(end, bool),
        }
    add_chunk(folder, new_metadata(level=task.split("/")[1], seed=0, episodes=episodes, expert={"name": "random"}), recorded)
    return str(folder)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("learned")
    ckpts = root / "checkpoints"
    for task in (TASK, OTHER):
        demos = random_demos(root / "demos" / task.split("/")[1], task)
        seed_dir = ckpts / task.replace("/", "_") / "seed0"

        def run(kind, out, *extra):
            args = [kind, "--task", task, "--demos", demos, "--out", str(seed_dir / out), "--steps", "2",
                    "--batch-size", "8", "--no-progress", *extra]
            assert train(args) == 0

        run("base", "base")
        base = str(seed_dir / "base" / "final.pt")
        variants = (("full", "rapac"), ("lora", "rapac-lora"), ("target", "rapac-target")) if task == TASK else (("full", "rapac"),)
        for variant, out in variants:
            run("rapac", out, "--base", base, "--variant", variant)
        run("a2c2", "a2c2", "--base", base)
    return ckpts


def test_every_learned_method_runs_through_the_executor(checkpoints, tmp_path, capsys):
    torch.manual_seed(0)
    args = ["--task", TASK, "--methods", "naive,rtc,a2c2,rapac", "--delays", "0,3", "--seeds", "0",
            "--episodes", "2", "--num-envs", "2", "--checkpoints", str(checkpoints), "--out", str(tmp_path)]
    assert evaluate(args) == 0
    records = json.loads((tmp_path / "results.json").read_text())
    assert {(r["method"], r["delay"]) for r in records} == {(m, d) for m in ("naive", "rtc", "a2c2", "rapac") for d in (0, 3)}
    by_method = {r["method"]: r for r in records}
    assert by_method["naive"]["checkpoint"].endswith("seed0/base/final.pt")
    assert by_method["rtc"]["checkpoint"] == by_method["naive"]["checkpoint"]
    assert by_method["a2c2"]["checkpoint"].endswith("seed0/a2c2/final.pt")
    assert by_method["rapac"]["checkpoint"].endswith("seed0/rapac/final.pt")
    assert all(r["action_noise"] == 0.1 and r["noise_scale"] == 1.0 and r["episodes"] == 2 for r in records)


def test_noise_scale_is_a_cell_of_its_own_and_a2c2_warns_off_its_training_scale(checkpoints, tmp_path, capsys):
    args = ["--task", TASK, "--methods", "naive,a2c2", "--delays", "0", "--seeds", "0", "--episodes", "2",
            "--num-envs", "2", "--checkpoints", str(checkpoints), "--out", str(tmp_path)]
    assert evaluate(args) == 0
    assert "warning" not in capsys.readouterr().err
    assert evaluate([*args, "--noise-scale", "0"]) == 0
    assert "learned to correct base chunks sampled at noise scale 1.0, now evaluated at 0.0" in capsys.readouterr().err
    records = json.loads((tmp_path / "results.json").read_text())
    assert sorted((r["method"], r["noise_scale"]) for r in records) == [
        ("a2c2", 0.0), ("a2c2", 1.0), ("naive", 0.0), ("naive", 1.0)]
    with pytest.raises(SystemExit, match="--noise-scale: noise_scale must be a finite number >= 0, got -1.0"):
        evaluate([*args, "--noise-scale", "-1"])


def test_several_tasks_give_their_equal_weight_mean(checkpoints, tmp_path, capsys):
    args = ["--task", f"{TASK},{OTHER}", "--delays", "0", "--seeds", "0", "--episodes", "2", "--num-envs", "2",
            "--checkpoints", str(checkpoints), "--out", str(tmp_path)]
    assert evaluate(args) == 0
    records = json.loads((tmp_path / "results.json").read_text())
    assert {(r["task"], r["method"]) for r in records} == {(t, m) for t in (TASK, OTHER) for m in ("naive", "rtc", "a2c2", "rapac")}
    rows = {" ".join(line.split()[:2]): line for line in capsys.readouterr().out.splitlines()}
    for m, label in (("naive", "Naive"), ("rapac", "RAPAC-DP")):
        rate = sum(r["success_rate"] for r in records if r["method"] == m) / 2
        assert f"{rate:.3f}" in rows[f"mean {label}"]
    assert (tmp_path / "success_vs_delay.png").stat().st_size > 0


def test_ablation_rows_for_learned_methods(checkpoints, tmp_path, capsys):
    args = ["--task", TASK, "--ablation", "--delays", "0,4", "--seeds", "0", "--episodes", "2", "--num-envs", "2",
            "--checkpoints", str(checkpoints), "--out", str(tmp_path)]
    assert evaluate(args) == 0
    out = capsys.readouterr().out
    assert "+ LoRA" in out and "+ response-aligned target" in out and "+ pending-action sequence" in out


def test_missing_checkpoint_names_the_file(tmp_path):
    with pytest.raises(SystemExit, match=r"seed7/rapac/final.pt is missing"):
        evaluate(["--task", TASK, "--methods", "rapac", "--delays", "0", "--seeds", "7", "--episodes", "1",
                  "--checkpoints", str(tmp_path), "--out", str(tmp_path / "out")])


def test_exported_checkpoints_drop_training_state_and_still_evaluate(checkpoints, tmp_path, capsys):
    from rapac_rl.export import main as export
    from rapac_rl.methods import load_actor
    from rapac_rl.policies.checkpoint import read_checkpoint

    assert export(["--task", TASK, "--source", str(checkpoints), "--dest", str(tmp_path / "shipped")]) == 0
    seed_dir = tmp_path / "shipped" / TASK.replace("/", "_") / "seed0"
    assert sorted(p.name for p in seed_dir.iterdir()) == ["a2c2", "base", "rapac", "rapac-lora", "rapac-target"]
    for trained in ("base", "rapac", "a2c2"):
        data = read_checkpoint(seed_dir / trained / "final.pt")
        full = read_checkpoint(checkpoints / TASK.replace("/", "_") / "seed0" / trained / "final.pt")
        assert data["train"] == {"args": full["train"]["args"]} and "optimizer" in full["train"]
    rapac = load_actor(seed_dir / "rapac" / "final.pt", task=TASK)
    assert rapac.checkpoint == str(seed_dir / "rapac" / "final.pt")
    assert evaluate(["--task", TASK, "--methods", "rapac,a2c2", "--delays", "2", "--episodes", "2", "--num-envs", "2",
                     "--checkpoints", str(tmp_path / "shipped"), "--out", str(tmp_path / "eval")]) == 0
    assert "warning" not in capsys.readouterr().err  # the exported A2C2 head keeps its training noise scale
    with pytest.raises(SystemExit, match="no final.pt"):
        export(["--task", TASK, "--seeds", "5", "--source", str(checkpoints), "--dest", str(tmp_path / "x")])


def test_a_half_precision_export_is_smaller_loads_into_float32_and_samples_nearly_the_same(checkpoints, tmp_path):
    import torch

    from rapac_rl.export import export_checkpoint
    from rapac_rl.policies.checkpoint import load_policy, read_checkpoint

    source = checkpoints / TASK.replace("/", "_") / "seed0" / "base" / "final.pt"
    full = export_checkpoint(source, tmp_path / "full.pt")
    half = export_checkpoint(source, tmp_path / "half.pt", half=True)
    assert half.stat().st_size < 0.75 * full.stat().st_size
    data = read_checkpoint(half)  # its hash is that of the float16 weights
    assert data["hash"] != read_checkpoint(full)["hash"]
    assert {t.dtype for t in data["state"].values() if t.numel() >= 1024} == {torch.float16}
    policies = [load_policy(p) for p in (full, half)]
    assert all(p.dtype == torch.float32 for p in policies[1].parameters())
    config = policies[0].config
    obs, noise = torch.randn(4, config.obs_dim), torch.randn(4, config.horizon, config.action_dim)
    chunks = [p.sample(obs, noise) for p in policies]
    assert 0 < (chunks[0] - chunks[1]).abs().max() < 0.05 * chunks[0].abs().max()


def test_rapac_bypass_is_the_base_delay_free_and_the_pathway_with_pending(checkpoints):
    from rapac_rl.cli.eval import delayed_env
    from rapac_rl.methods import MethodContext, methods_for

    def executed(method, delay):
        built = methods_for(TASK)[method].build(MethodContext(TASK, 0, 8, 4, checkpoints, noise_scale=0.0))
        env = delayed_env(TASK, 3, 0.0, 8, 4, delay, built.alignment, built.corrector)
        env.set_seed(0)
        return env.rollout(24, built.actor, break_when_any_done=False)["executed_action"]

    assert torch.equal(executed("rapac-bypass", 0), executed("naive", 0))
    assert not torch.allclose(executed("rapac", 0), executed("naive", 0))
    # d = 3: the first request has nothing pending (the base's chunk), every later one has 3
    bypassed, compensated = executed("rapac-bypass", 3), executed("rapac", 3)
    assert not torch.equal(bypassed, compensated)
    assert not torch.allclose(bypassed, executed("naive", 3))


def test_rapac_bypass_d0_is_the_base_on_a_delay_free_link_and_the_pathway_on_every_request_otherwise(checkpoints):
    from rapac_rl.cli.eval import delayed_env
    from rapac_rl.methods import MethodContext, methods_for

    def executed(method, delay):
        built = methods_for(TASK)[method].build(MethodContext(TASK, 0, 8, 4, checkpoints, noise_scale=0.0,
                                                              delay=delay))
        env = delayed_env(TASK, 3, 0.0, 8, 4, delay, built.alignment, built.corrector)
        env.set_seed(0)
        return env.rollout(24, built.actor, break_when_any_done=False)["executed_action"]

    assert torch.equal(executed("rapac-bypass-d0", 0), executed("naive", 0))
    # d = 3: the pathway serves the first request too, where rapac-bypass gives the base's chunk
    gated = executed("rapac-bypass-d0", 3)
    assert torch.equal(gated, executed("rapac", 3))
    assert not torch.equal(gated, executed("rapac-bypass", 3))
    with pytest.raises(ValueError, match="rapac-bypass-d0 on .*not a fixed integer"):
        methods_for(TASK)["rapac-bypass-d0"].build(MethodContext(TASK, 0, 8, 4, checkpoints))


def test_several_checkpoint_roots_take_each_seed_from_the_first_that_holds_it(checkpoints, tmp_path, capsys):
    import shutil

    other = tmp_path / "other"
    seed_dir = TASK.replace("/", "_")
    shutil.copytree(checkpoints / seed_dir / "seed0", other / seed_dir / "seed1")
    shutil.copytree(checkpoints / seed_dir / "seed0", other / seed_dir / "seed0")  # shadowed by the first root
    args = ["--task", TASK, "--methods", "naive,rapac", "--delays", "0", "--seeds", "0,1", "--episodes", "2",
            "--num-envs", "2", "--checkpoints", f"{checkpoints},{other}", "--out", str(tmp_path / "eval")]
    assert evaluate(args) == 0
    records = json.loads((tmp_path / "eval" / "results.json").read_text())
    roots = {(r["method"], r["seed"]): r["checkpoint"].split(f"/{seed_dir}/")[0] for r in records}
    assert roots == {("naive", 0): str(checkpoints), ("rapac", 0): str(checkpoints),
                     ("naive", 1): str(other), ("rapac", 1): str(other)}
    by_seed = {s: sorted(h for r in records if r["seed"] == s for h in r["checkpoints"].values()) for s in (0, 1)}
    assert by_seed[0] == by_seed[1]  # the same files, found in two places
    with pytest.raises(SystemExit):
        evaluate([*args[:-4], "--checkpoints", ",", "--out", str(tmp_path / "none")])
    assert "--checkpoints: give at least one folder, got ','" in capsys.readouterr().err
