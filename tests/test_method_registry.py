"""The method registry and the task-family profiles: what train, eval, export and the pipeline read."""

from __future__ import annotations

import doctest
import importlib
import json
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from rapac_rl.methods import methods_for, register, trainings, unregister

ROOT = Path(__file__).resolve().parents[1]
LEARNED = "kinetix/cartpole_thrust"


def python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env=os.environ | {"PYTHONPATH": str(ROOT)}).stdout


@pytest.mark.parametrize("name", ["rapac_rl.profiles", "rapac_rl.methods", "rapac_rl.methods.registry",
                                  "rapac_rl.cli.train"])
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_every_method_declares_its_folder_alignment_and_training():
    learned = methods_for(LEARNED)
    assert {n: (m.folder, m.alignment, m.default) for n, m in learned.items()} == {
        "naive": ("base", "request", True), "rtc": ("base", "request", True), "rtc-hard": ("base", "request", False),
        "a2c2": ("a2c2", "request", True), "rapac": ("rapac", "response", True),
        "rapac-lora": ("rapac-lora", "request", False), "rapac-target": ("rapac-target", "response", False),
        "rapac-delay": ("rapac-delay", "response", False), "rapac-bypass": ("rapac", "response", False),
        "rapac-bypass-d0": ("rapac", "response", False)}
    assert methods_for("robomimic/can") == learned
    pendulum = methods_for("gym/Pendulum-v1")
    assert {n: (m.folder, m.alignment) for n, m in pendulum.items()} == {
        "naive": (None, "request"), "pending-aware": (None, "response"), "response-blind": (None, "response")}
    assert {n: (t.kind, t.needs_base, t.fixed.get("variant")) for n, t in trainings().items()} == {
        "base": ("base", False, None), "a2c2": ("a2c2", True, None), "rapac": ("rapac", True, "full"),
        "rapac-lora": ("rapac", True, "lora"), "rapac-target": ("rapac", True, "target"),
        "rapac-delay": ("rapac", True, "delay")}
    assert learned["a2c2"].corrector is not None and learned["rapac"].corrector is None
    with pytest.raises(ValueError, match="no evaluation methods for task 'gym/CartPole-v1'"):
        methods_for("gym/CartPole-v1")
    with pytest.raises(ValueError, match="a method 'naive' is already registered"):
        register(replace(learned["naive"], tasks=("kinetix/catapult",)))


def test_list_methods_and_help_load_no_torch():
    code = ("import runpy, sys\nsys.argv = ['x', '--list-methods']\ntry:\n    runpy.run_module('rapac_rl.eval', "
            "run_name='__main__')\nexcept SystemExit:\n    pass\nprint('LOADED', 'torch' in sys.modules)")
    out = python(code).splitlines()
    assert out[-1] == "LOADED False"
    rows = {line.split()[0]: " ".join(line.split()[1:]) for line in out[1:] if line[:1].isalpha()}
    assert rows["rapac*"].startswith("RAPAC-DP response rapac kinetix/, robomimic/")
    assert rows["rtc-hard"].startswith("RTC (hard mask) request base kinetix/, robomimic/")
    assert rows["pending-aware*"].startswith("Pending-aware response - gym/Pendulum-v1")
    assert python("import sys, rapac_rl.cli.profile, rapac_rl.cli.demos, rapac_rl.methods; "
                  "print('torch' in sys.modules)").strip() == "False"


def test_eval_defaults_are_the_profiles_and_keep_the_committed_cells_identity():
    from rapac_rl.cli.eval import build_parser, make_cell, resolve_chunking
    from rapac_rl.results import identity_field, same_numbers

    expected = {"kinetix/cartpole_thrust": (8, 4, 0.1, 1.0, [0, 1, 2, 3, 4]),
                "robomimic/can": (16, 8, 0.0, 1.0, list(range(8))),
                "gym/Pendulum-v1": (8, 4, 0.3, 1.0, [0, 1, 2, 3, 4])}
    for task, (horizon, execute, action_noise, noise_scale, delays) in expected.items():
        args = build_parser().parse_args(["--task", task])
        resolve_chunking(args)
        cell = make_cell(args, {}, task, "naive", 0, 0)
        assert (cell["horizon"], cell["execute"], cell["action_noise"], cell["noise_scale"], args.delays) == \
            (horizon, execute, action_noise, noise_scale, delays), task
        assert (cell["episodes"], cell["num_envs"], cell["workers"], cell["sampler"]) == (200, 25, 1, None)
    committed = json.loads((ROOT / "results" / "eval_default" / "results.json").read_text())[0]
    args = build_parser().parse_args([])
    resolve_chunking(args)
    cell = make_cell(args, {}, LEARNED, committed["method"], committed["delay"], 0)
    same = ("horizon", "execute", "action_noise", "noise_scale", "episodes", "num_envs", "workers",
            "sampler", "estimator", "remote", "control_hz", "checkpoint")
    assert {k: cell[k] for k in same} == {k: identity_field(committed, k) for k in same}
    assert same_numbers(committed["task"], identity_field(committed, "protocol"), cell["protocol"])


def resolved(*argv: str):
    from rapac_rl.cli.train import build_parser, resolve_config

    return resolve_config(build_parser().parse_args([*argv, "--demos", "d", "--out", "o"]))


def test_train_defaults_are_what_the_pipeline_passed_before_the_profiles():
    can, base = ("--task", "robomimic/can"), ("--base", "b.pt")
    assert resolved("base", *can) == resolved("base", *can, "--steps", "10000", "--lr", "5e-4", "--batch-size", "128",
                                              "--warmup-steps", "250")
    robomimic_base = resolved("base", *can)
    assert (robomimic_base.policy, robomimic_base.horizon, robomimic_base.ema, robomimic_base.weight_decay,
            robomimic_base.lr_schedule) == ("dit", 16, True, 1e-3, "cosine")
    for variant, method in (("full", "rapac"), ("lora", "rapac-lora"), ("target", "rapac-target"),
                            ("delay", "rapac-delay")):
        old = resolved("rapac", *can, *base, "--variant", variant, "--steps", "4000", "--lr", "5e-4")
        assert old == resolved(method, *can, *base) and (old.method, old.variant, old.max_delay) == (method, variant, 7)
    pathway = resolved("a2c2", *can, *base)
    assert (pathway.steps, pathway.batch_size, pathway.lr, pathway.warmup_steps, pathway.noise_scale) == \
        (4000, 128, 5e-4, 500, 1.0)
    kinetix = ("--task", LEARNED)
    assert resolved("base", *kinetix) == resolved("base", *kinetix, "--steps", "32000", "--size", "cpu")
    assert resolved("a2c2", *kinetix, *base) == resolved("a2c2", *kinetix, *base, "--steps", "6000",
                                                         "--noise-scale", "1")
    flow = resolved("rapac", *kinetix, *base)
    assert (flow.lr, flow.batch_size, flow.ema, flow.max_delay, flow.noise_scale, flow.min_delay) == \
        (3e-4, 256, False, 4, None, 0)
    assert resolved("rapac", *kinetix, *base, "--min-delay", "4").min_delay == 4
    assert resolved("base", *kinetix).min_delay is None


def test_train_refuses_flags_its_training_does_not_read(capsys):
    from rapac_rl.cli.train import main

    for argv, message in ((["base", "--variant", "lora"], "--variant lora does not apply to base training"),
                          (["rapac-lora", "--base", "b", "--variant", "full"],
                           "--variant full does not apply to rapac-lora training; train rapac"),
                          (["base", "--max-delay", "3"], "--max-delay applies to rapac, rapac-lora, rapac-target"),
                          (["base", "--noise-scale", "1"], "--noise-scale applies to a2c2 training"),
                          (["base", "--min-delay", "1"], "--min-delay applies to rapac, rapac-lora"),
                          (["rapac", "--base", "b", "--min-delay", "5"], "--min-delay 5 is above --max-delay 4"),
                          (["rapac-lora", "--base", "b", "--min-delay", "2"],
                           "--min-delay 2: rapac-lora trains on request-aligned targets, which have no delay")):
        with pytest.raises(SystemExit) as refused:
            main([*argv, "--task", LEARNED, "--demos", "d", "--out", "o"])
        assert refused.value.code == 2 and message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["base", "--task", "nowhere/x", "--demos", "d", "--out", "o"])
    assert "no task family 'nowhere'" in capsys.readouterr().err


def fake_python(tmp_path: Path) -> tuple[Path, Path]:
    """A ``python`` on PATH that logs every command (fields split by \\x1f) and only runs the profile."""
    log, bin_dir = tmp_path / "commands.log", tmp_path / "bin"
    bin_dir.mkdir()
    script = bin_dir / "python"
    script.write_text(f"""#!/usr/bin/env bash
if [[ "$1 $2" == "-m rapac_rl.cli.profile" ]]; then exec {sys.executable} "$@"; fi
printf '%s\\x1f' "$@" >> {log}; echo >> {log}
if [[ $1 == - ]]; then cat > /dev/null; fi
""")
    script.chmod(0o755)
    return bin_dir, log


def pipeline_commands(tmp_path: Path, task: str, **env: str) -> list[list[str]]:
    bin_dir, log = fake_python(tmp_path)
    environment = os.environ | {"PATH": f"{bin_dir}:{os.environ['PATH']}", "PYTHONPATH": str(ROOT)} | env
    done = subprocess.run([str(ROOT / "scripts" / "pipeline.sh"), task, "0"], cwd=tmp_path, env=environment,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return [line.split("\x1f")[:-1] for line in log.read_text().splitlines()]


def test_pipeline_replays_an_absolute_task_from_its_delta_task_record(tmp_path):
    (tmp_path / "demo_records" / "robomimic").mkdir(parents=True)
    (tmp_path / "demo_records" / "robomimic" / "square.npz").touch()
    commands = pipeline_commands(tmp_path, "robomimic/square_abs", METHODS="naive")
    assert commands[0] == ["-m", "rapac_rl.demos", "robomimic/square_abs", "--out", "data/robomimic/square_abs.hdf5",
                           "--from-record", "demo_records/robomimic/square.npz", "--workers", "2"]


def test_pipeline_runs_the_registry_methods_with_the_profile_defaults(tmp_path):
    commands = pipeline_commands(tmp_path, "robomimic/can")
    assert commands[0] == ["-m", "rapac_rl.demos", "robomimic/can", "--out", "data/robomimic/can.hdf5",
                           "--episodes", "200", "--save-record", "demo_records/robomimic/can.npz"]
    trained = [c for c in commands if c[:2] == ["-m", "rapac_rl.train"]]
    assert [c[2] for c in trained] == ["base", "a2c2", "rapac", "rapac-lora", "rapac-target"]
    assert trained[0][3:] == ["--size", "cpu", "--task", "robomimic/can", "--demos", "data/robomimic/can.hdf5",
                              "--seed", "0", "--out", "checkpoints/robomimic_can/seed0/base", "--no-progress"]
    before = {"base": ["--steps", "10000", "--lr", "5e-4", "--batch-size", "128", "--warmup-steps", "250"],
              "rapac": ["--variant", "full", "--steps", "4000", "--lr", "5e-4"], "a2c2": ["--steps", "4000", "--lr", "5e-4"],
              "rapac-lora": ["--variant", "lora", "--steps", "4000", "--lr", "5e-4"],
              "rapac-target": ["--variant", "target", "--steps", "4000", "--lr", "5e-4"]}
    for command in trained:
        method, rest = command[2], command[3:]
        old = "rapac" if method.startswith("rapac") else method
        assert resolved(method, *rest) == resolved(old, *rest, *before[method]), method
    assert "--base" in trained[1] and "pretrained/robomimic_can/seed0/base/final.pt" in trained[1]
    exported = [c for c in commands if c[0] == "-c"]
    assert [Path(c[-2]).parent.name for c in exported] == ["base", "a2c2", "rapac", "rapac-lora", "rapac-target"]
    assert {c[-1] for c in exported} == {"0"}  # HALF: float32 unless asked
    evaluated = [c for c in commands if c[:2] == ["-m", "rapac_rl.eval"]]
    assert all(c[c.index("--episodes") + 1] == "50" and c[c.index("--num-envs") + 1] == "5"
               and c[c.index("--workers") + 1] == "2" and c[c.index("--checkpoints") + 1] == "pretrained"
               for c in evaluated)
    cells = [(c[c.index("--methods") + 1], c[c.index("--delays") + 1]) for c in evaluated if "--methods" in c]
    assert cells[0] == ("naive", "0")  # BASE_BAR's cell, before any pathway is trained
    methods = ("naive", "rtc", "a2c2", "rapac", "rapac-lora", "rapac-target", "rapac-bypass")
    assert set(cells[1:-1]) == {(m, str(d)) for m in methods for d in range(8)}
    assert cells[-1] == ("naive,rtc,a2c2,rapac", "0,1,2,3,4,5,6,7")
    assert evaluated[-1][-3:] == ["--ablation", "--delays", "0,1,2,3,4,5,6,7"]
    assert any(c[0] == "-" and c[3] == "0.8" for c in commands)  # the BASE_BAR check


def test_pipeline_keeps_its_environment_overrides(tmp_path):
    commands = pipeline_commands(tmp_path, "kinetix/cartpole_thrust", RECORDS=str(ROOT / "demo_records"),
                                 WORKERS="2", STEPS="3", BASE_STEPS="4", ABLATION="0", BASE_BAR="0.5",
                                 EVAL_EPISODES="7")
    assert commands[0] == ["-m", "rapac_rl.demos", "kinetix/cartpole_thrust", "--out", "data/demos/cartpole_thrust",
                           "--from-record", str(ROOT / "demo_records/kinetix/cartpole_thrust.npz"), "--workers", "2"]
    trained = [c for c in commands if c[:2] == ["-m", "rapac_rl.train"]]
    assert [(c[2], c[c.index("--steps") + 1]) for c in trained] == [("base", "4"), ("a2c2", "3"), ("rapac", "3")]
    assert not [c for c in commands if c[0] == "-c"]  # Kinetix exports nothing unless PRETRAINED is set
    evaluated = [c for c in commands if c[:2] == ["-m", "rapac_rl.eval"]]
    assert all(c[c.index("--episodes") + 1] == "7" and c[c.index("--checkpoints") + 1] == "checkpoints"
               for c in evaluated)
    assert not any("--ablation" in c for c in evaluated) and any(c[0] == "-" and c[3] == "0.5" for c in commands)


def test_a_task_profile_base_size_reaches_train_and_the_pipeline(tmp_path, monkeypatch):
    from rapac_rl.profiles import KINETIX, PROFILES

    walker = ("--task", "kinetix/mjc_walker")
    assert resolved("base", *walker).size == "cpu"  # the teacher recipe's size (rapac_rl/profiles.py)
    monkeypatch.setitem(PROFILES, "kinetix", replace(KINETIX, base_size=(("kinetix/mjc_walker", "paper"),)))
    assert resolved("base", *walker).size == "paper" and resolved("base", *walker, "--size", "cpu").size == "cpu"
    assert resolved("base", "--task", LEARNED).size == "cpu"

    def base_size(folder: str, **env: str) -> str:
        (tmp_path / folder).mkdir()
        base = next(c for c in pipeline_commands(tmp_path / folder, "kinetix/mjc_walker", **env)
                    if c[:3] == ["-m", "rapac_rl.train", "base"])
        return base[base.index("--size") + 1]

    assert (base_size("profile"), base_size("override", SIZE="medium")) == ("cpu", "medium")


def test_a_task_profile_base_steps_reach_train_and_the_profile_command():
    from rapac_rl.profiles import ROBOMIMIC, profile_field

    square_abs, square = ("--task", "robomimic/square_abs"), ("--task", "robomimic/square")
    assert dict(ROBOMIMIC.base_steps)["robomimic/square_abs"] != ROBOMIMIC.base.steps
    assert resolved("base", *square_abs).steps == profile_field("robomimic/square_abs", "base.steps") == 30_000
    assert resolved("base", *square).steps == profile_field("robomimic/square", "base.steps") == ROBOMIMIC.base.steps
    assert resolved("base", *square_abs, "--steps", "7").steps == 7
    assert resolved("rapac", *square_abs, "--base", "b.pt").steps == ROBOMIMIC.pathway.steps  # a pathway's own recipe


@pytest.fixture
def toy_methods():
    """Registers, for one test, a copy of A2C2 under another name and checkpoint kind, and an RTC variant."""
    from rapac_rl.methods.a2c2 import A2C2
    from rapac_rl.methods.registry import Method, load_checkpoint

    def rtc_beta1(ctx, path):
        from rapac_rl.baselines.rtc import RTCConfig

        return load_checkpoint(ctx, path, rtc=RTCConfig(beta=1.0, execute=ctx.execute))

    toy = register(replace(A2C2, name="toy", label="Toy", training=replace(A2C2.training, kind="toy")))
    beta1 = register(Method(name="rtc-beta1", label="RTC (beta 1)", description="RTC clipped at 1",
                            alignment="request", tasks=("kinetix/",), load=rtc_beta1, reuses="base"))
    yield toy, beta1
    unregister("toy")
    unregister("rtc-beta1")


def test_a_registered_method_is_trained_evaluated_and_exported(tmp_path, toy_methods, capsys):
    from rapac_rl.cli.eval import build_parser as eval_parser
    from rapac_rl.cli.eval import format_methods
    from rapac_rl.cli.eval import main as evaluate
    from rapac_rl.cli.export import main as export
    from rapac_rl.cli.train import build_parser as train_parser
    from rapac_rl.cli.train import main as train
    from rapac_rl.policies import read_checkpoint
    from test_eval_learned import random_demos

    assert "toy" in train_parser()._actions[1].choices and "rtc-beta1" in format_methods()
    assert "rtc-beta1" in re.sub(r"-\s+", "-", eval_parser().format_help())  # argparse may wrap at the hyphen
    demos = random_demos(tmp_path / "demos")
    seed_dir = tmp_path / "checkpoints" / "kinetix_cartpole_thrust" / "seed0"
    common = ["--task", LEARNED, "--demos", demos, "--steps", "2", "--batch-size", "8", "--no-progress"]
    assert train(["base", *common, "--out", str(seed_dir / "base")]) == 0
    assert train(["toy", *common, "--out", str(seed_dir / "toy"), "--base", str(seed_dir / "base" / "final.pt")]) == 0
    saved = read_checkpoint(seed_dir / "toy" / "final.pt")
    assert saved["kind"] == "toy" and saved["train"]["args"]["method"] == "toy"
    assert saved["train"]["args"]["noise_scale"] == 1.0  # the toy copied A2C2's options: the task's scale
    out = tmp_path / "eval"
    assert evaluate(["--task", LEARNED, "--methods", "naive,toy,rtc-beta1", "--delays", "1", "--episodes", "2",
                     "--num-envs", "2", "--checkpoints", str(tmp_path / "checkpoints"), "--out", str(out)]) == 0
    assert "Toy" in capsys.readouterr().out
    records = {r["method"]: r for r in json.loads((out / "results.json").read_text())}
    assert records["toy"]["checkpoint"] == str(seed_dir / "toy" / "final.pt")
    assert records["rtc-beta1"]["checkpoint"] == records["naive"]["checkpoint"] == str(seed_dir / "base" / "final.pt")
    loaded = sorted(records["toy"]["checkpoints"])
    assert len(loaded) == 2 and loaded[1] == str(seed_dir / "toy" / "final.pt") and loaded[0].endswith("base/final.pt")
    assert export(["--task", LEARNED, "--source", str(tmp_path / "checkpoints"), "--dest", str(tmp_path / "out")]) == 0
    exported = read_checkpoint(tmp_path / "out" / "kinetix_cartpole_thrust" / "seed0" / "toy" / "final.pt")
    assert exported["train"] == {"args": saved["train"]["args"]}
