"""What a careless run meets (issue 22), run the way a user runs the commands: stale cells, corrupt
checkpoints, bad input, reproducibility, Ctrl-C, readable output, training stops and ``--help``.

Signals, exit statuses and what reaches a log file are checked on subprocesses; the rest calls
the command's ``main`` in this process, which prints and exits the same way but skips the
seconds of importing torchrl anew.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rapac_rl.cli.eval import main as eval_main
from rapac_rl.results import PROTOCOL, ResultStore, format_table, summarize

ROOT = Path(__file__).resolve().parents[1]
PENDULUM = ["--task", "gym/Pendulum-v1", "--seeds", "0", "--num-envs", "2"]
SHIPPED = ROOT / "pretrained" / "kinetix_cartpole_thrust" / "seed0"


def command(module: str, *args, check_rc: int | None = 0, **kwargs) -> subprocess.CompletedProcess:
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True,
                         env=env, **kwargs)
    if check_rc is not None:
        assert out.returncode == check_rc, out.stderr
    return out


def evaluate(*args, **kwargs) -> subprocess.CompletedProcess:
    return command("rapac_rl.eval", *args, **kwargs)


def evaluate_here(capsys, *args) -> str:
    """Runs ``python -m rapac_rl.eval ARGS`` in this process; returns what it printed."""
    capsys.readouterr()
    assert eval_main(list(map(str, args))) == 0
    return capsys.readouterr().out


def failure(capsys, main, *args) -> str:
    """Runs a command's ``main`` in this process as it fails; returns its error, checked to be one line."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(list(map(str, args)))
    message = stop.value.code if isinstance(stop.value.code, str) else capsys.readouterr().err.strip()
    assert stop.value.code not in (0, None) and "\n" not in message and "Traceback" not in message
    return message


def records(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())


def one_line_error(run: subprocess.CompletedProcess) -> str:
    """The command failed with exactly one line on stderr and no traceback; returns that line."""
    assert run.returncode != 0
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    return lines[0]


# 1. ------------------------------------------------------------------ stale cells
def test_a_changed_setting_runs_a_new_cell_instead_of_returning_the_stored_one(tmp_path, capsys):
    base = [*PENDULUM, "--methods", "naive", "--delays", "3", "--out", tmp_path]
    evaluate_here(capsys, *base, "--episodes", 2)
    again = evaluate_here(capsys, *base, "--episodes", 4)
    assert "1 cells, 0 already" in again and "differ in episodes (1)" in again
    noisier = evaluate_here(capsys, *base, "--episodes", 4, "--action-noise", 0.5, "--horizon", 12)
    assert "differ in" in noisier and "action_noise (2)" in noisier and "horizon (2)" in noisier
    stored = records(tmp_path)
    assert sorted((r["episodes"], r["action_noise"]) for r in stored) == [(2, 0.3), (4, 0.3), (4, 0.5)]
    assert all(r["protocol"] == PROTOCOL and r["num_envs"] == 2 for r in stored)
    same = evaluate_here(capsys, *base, "--episodes", 4)
    assert "1 cells, 1 already" in same and len(records(tmp_path)) == 3


def test_a_checkpoint_with_new_content_is_a_new_cell(tmp_path, capsys):
    checkpoints = tmp_path / "checkpoints" / "kinetix_cartpole_thrust" / "seed0"
    shutil.copytree(SHIPPED / "base", checkpoints / "base")
    args = ["--methods", "naive", "--delays", "0", "--episodes", 2, "--num-envs", 2,
            "--checkpoints", tmp_path / "checkpoints", "--out", tmp_path / "eval"]
    evaluate_here(capsys, *args)
    first = records(tmp_path / "eval")[0]
    assert first["checkpoints"] == {str(checkpoints / "base" / "final.pt"): _sha256(checkpoints / "base" / "final.pt")}
    _retrain_in_place(checkpoints / "base" / "final.pt")
    again = evaluate_here(capsys, *args)
    assert "0 already" in again and "differ in checkpoints (1)" in again
    assert len(records(tmp_path / "eval")) == 2


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def _retrain_in_place(path: Path) -> None:
    """Stands in for training the base again: other weights, a valid checkpoint."""
    import torch

    from rapac_rl.policies.checkpoint import content_hash, read_checkpoint, write_checkpoint_data

    data = read_checkpoint(path)
    name = next(k for k, v in data["state"].items() if v.is_floating_point())
    data["state"][name] = data["state"][name] + torch.full_like(data["state"][name], 1e-3)
    data["hash"] = content_hash(data["spec"], data["state"])
    write_checkpoint_data(data, path)


def test_committed_records_from_before_cell_identity_are_matched_on_what_they_store():
    """The committed Kinetix records have no protocol, num_envs, workers or checkpoint hashes: they are
    matched on the settings they store plus the defaults of their time, never on less; protocol 2 gave
    their numbers on Kinetix, the port's fidelity fixes (protocol 3) do not."""
    store = ResultStore(ROOT / "results" / "kinetix" / "results.json")
    old = store.records[0]
    assert "protocol" not in old and "checkpoints" not in old and "noise_scale" not in old
    cell = {k: old[k] for k in ("task", "method", "delay", "seed", "episodes", "horizon", "execute", "action_noise")}
    cell |= {"noise_scale": 1.0, "num_envs": 25, "workers": 1, "protocol": 2, "checkpoint": old["checkpoint"],
             "checkpoints": {old["checkpoint"]: "0" * 64}}
    assert store.find(cell) is old
    assert [names for r, names in store.variants(cell | {"protocol": PROTOCOL}) if r is old] == [["protocol"]]
    for changed, name in ((dict(num_envs=10), "num_envs"), (dict(episodes=200), "episodes"),
                          (dict(noise_scale=0.0), "noise_scale"), (dict(checkpoint="elsewhere/final.pt"), "checkpoints")):
        assert store.find(cell | changed) is not old
        assert [names for r, names in store.variants(cell | changed) if r is old] == [[name]]


def test_a_record_of_the_old_protocol_on_pendulum_is_not_reused(tmp_path, capsys):
    """Protocol 1 gave other numbers on Pendulum (its first episodes were unseeded): such a record stays
    beside, and the cell runs again."""
    old = {"task": "gym/Pendulum-v1", "method": "naive", "delay": 0, "seed": 0, "episodes": 2, "success_rate": 1.0,
           "horizon": 8, "execute": 4, "action_noise": 0.3, "checkpoint": None}  # as the command wrote it then
    (tmp_path / "results.json").write_text(json.dumps([old]))
    again = evaluate_here(capsys, *PENDULUM, "--methods", "naive", "--delays", "0", "--episodes", 2, "--num-envs", 25,
                          "--out", tmp_path)
    assert "0 already" in again and "differ in protocol (1)" in again


# 2. ------------------------------------------------------------------ corrupt checkpoints
def test_corrupt_checkpoints_are_named_at_once_and_never_loaded_unsafely(tmp_path):
    seed_dir = tmp_path / "kinetix_cartpole_thrust" / "seed0"
    good = (SHIPPED / "base" / "final.pt").read_bytes()
    corrupt = {"base": good[: len(good) // 2], "rapac": b"", "a2c2": b"just some text\n",
               "rapac-lora": os.urandom(4096)}
    for trained, content in corrupt.items():
        (seed_dir / trained).mkdir(parents=True)
        (seed_dir / trained / "final.pt").write_bytes(content)
    run = evaluate("--methods", "naive,a2c2,rapac,rapac-lora", "--delays", 0, "--episodes", 1,
                   "--checkpoints", tmp_path, "--out", tmp_path / "eval", check_rc=None)
    line = one_line_error(run)
    assert line.startswith("error: 4 checkpoint(s) cannot be used:")
    for trained in corrupt:
        assert f"{seed_dir / trained / 'final.pt'} is not a valid checkpoint" in line
    assert "the file is empty" in line and "truncated" in line
    assert "weights_only" not in line.replace("weights_only=True", "") and "False" not in line
    assert not (tmp_path / "eval" / "results.json").exists()


# 3. ------------------------------------------------------------------ bad input, found first
@pytest.mark.parametrize("args, message", [
    (["--task", "kinetix/nope"], "unknown task 'kinetix/nope'; known: kinetix/grasp_easy, kinetix/catapult"),
    (["--delays", "4-2"], "the range '4-2' is empty; write low-high with low <= high"),
    (["--horizon", "4", "--execute", "8"], "--execute K=8 must be at most --horizon H=4"),
    (["--seeds", "-1"], "--seeds: expected non-negative integers like '0-4' or '0,2,4', got '-1'"),
    (["--episodes", "0"], "--episodes: expected an integer >= 1, got '0'"),
    (["--methods", "rapac,best"], "unknown method(s) ['best'] for kinetix/cartpole_thrust; available: naive, rtc"),
])
def test_bad_input_is_one_line_naming_the_value(tmp_path, capsys, args, message):
    assert message in failure(capsys, eval_main, *args, "--out", tmp_path)


def test_an_unwritable_out_fails_before_the_first_cell(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert f"--out {blocker / 'eval'}: cannot write there" in failure(capsys, eval_main, *PENDULUM, "--out", blocker / "eval")
    assert "cells" not in capsys.readouterr().out


def test_every_missing_checkpoint_of_kinetix_all_is_listed_at_once(tmp_path, capsys):
    line = failure(capsys, eval_main, "--task", "kinetix/all", "--checkpoints", tmp_path, "--out", tmp_path / "eval")
    assert line.startswith("error: 36 checkpoint(s) cannot be used:") and line.count("is missing") == 36


def test_seeds_are_non_negative_in_train_as_in_eval(tmp_path):
    run = command("rapac_rl.train", "base", "--task", "kinetix/cartpole_thrust", "--demos", tmp_path,
                  "--out", tmp_path, "--seed", "-1", check_rc=None)
    assert one_line_error(run) == ("python -m rapac_rl.train: error: argument --seed: expected a non-negative "
                                   "integer, got '-1' (see python -m rapac_rl.train --help)")


# 4. ------------------------------------------------------------------ reproducibility
def test_the_same_command_twice_gives_identical_records(tmp_path, capsys):
    """Before protocol 2 the first episode of every env copy started unseeded: a third of these differed."""
    args = [*PENDULUM, "--methods", "naive", "--delays", 3, "--episodes", 6, "--num-envs", 3]
    evaluate_here(capsys, *args, "--out", tmp_path / "first")
    evaluate_here(capsys, *args, "--out", tmp_path / "second")
    first, second = ([{k: v for k, v in r.items() if k != "seconds"} for r in records(tmp_path / d)]
                     for d in ("first", "second"))
    assert first == second


# 5. ------------------------------------------------------------------ Ctrl-C
def interrupt_when(proc: subprocess.Popen, ready, timeout: float = 120) -> tuple[str, str]:
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the command never got there"
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)


def test_ctrl_c_says_what_is_saved_and_how_to_resume(tmp_path, capsys):
    out = tmp_path / "eval"
    args = [*PENDULUM, "--methods", "naive", "--delays", "0-3", "--episodes", 2, "--out", out]
    # a test run started in the background (nohup ... &) passes SIGINT on ignored; the command must see it
    proc = subprocess.Popen([sys.executable, "-m", "rapac_rl.eval", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ | {"PYTHONPATH": str(ROOT)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _, err = interrupt_when(proc, lambda: (out / "results.json").exists())
    assert proc.returncode == 130 and "Traceback" not in err
    saved = len(records(out))
    assert err.strip().splitlines()[-1] == (
        f"interrupted: {saved} of 4 cells are saved in {out / 'results.json'}; resume with: "
        f"python -m rapac_rl.eval {' '.join(map(str, args))}")
    assert 1 <= saved < 4
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]  # no lock file, no temporary file
    assert f"4 cells, {saved} already" in evaluate_here(capsys, *args)
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "success_vs_delay.png"]


# 6. ------------------------------------------------------------------ readable output
def test_table_uses_method_names_in_the_papers_order_and_std_only_with_several_seeds(tmp_path, capsys):
    out = evaluate_here(capsys, *PENDULUM, "--delays", 0, "--episodes", 2, "--out", tmp_path)
    rows = [line.split("  ")[1].strip() for line in out.splitlines() if line.startswith("gym/Pendulum-v1  ")]
    assert rows == ["Naive", "Pending-aware", "Response-blind"]
    assert "+-" not in out and "one seed" in out
    cells = [{"task": "t", "method": m, "delay": 0, "seed": s, "episodes": 10, "success_rate": 0.5}
             for m in ("rapac", "a2c2", "naive", "rtc") for s in (0, 1)]
    from rapac_rl.methods import methods_for

    table = format_table(summarize(cells), [0], {m.name: m.label for m in methods_for("kinetix/cartpole_thrust").values()})
    assert [line.split()[1] for line in table.splitlines()[1:5]] == ["Naive", "RTC", "A2C2", "RAPAC-DP"]
    assert "0.500 +-0.000 [0.112]" in table and "across 2 seeds" in table
    from rapac_rl.results import format_ablation_table

    one_seed = format_ablation_table([c for c in cells if c["seed"] == 0], [("Naive", "naive")], [0], [0], [0])
    assert one_seed.splitlines()[1].split() == ["Naive", "50.0", "50.0", "50.0", "50.0"] and "one seed" in one_seed


def test_plot_keeps_equal_lines_apart_and_shows_the_standard_error():
    from rapac_rl.results import draw_success_vs_delay

    cells = [{"task": "t", "method": m, "delay": d, "seed": 0, "episodes": 100, "success_rate": 0.9}
             for m in ("a2c2", "rapac") for d in (0, 4)]
    summary = summarize(cells)
    fig = draw_success_vs_delay(summary, "a title", {"a2c2": "A2C2", "rapac": "RAPAC-DP"})
    ax = fig.axes[0]
    a2c2, rapac = (c for c in ax.containers)
    (a2c2_line, _, (a2c2_bars,)), (rapac_line, _, _) = a2c2.lines, rapac.lines
    assert list(a2c2_line.get_ydata()) == list(rapac_line.get_ydata()) == [0.9, 0.9]
    assert all(x1 != x2 for x1, x2 in zip(a2c2_line.get_xdata(), rapac_line.get_xdata()))
    assert a2c2_line.get_marker() != rapac_line.get_marker()
    low, high = a2c2_bars.get_segments()[0][:, 1]
    assert high - low == pytest.approx(2 * summary[("t", "a2c2", 0)]["se"])
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["A2C2", "RAPAC-DP"]


def test_progress_in_a_log_file_is_plain_lines(tmp_path, capsys):
    args = [*PENDULUM, "--methods", "naive", "--delays", "0,1", "--episodes", 2, "--out", tmp_path]
    err = evaluate(*args).stderr
    assert "\r" not in err and "\x1b[" not in err
    assert "cells: 2/2 (100%)" in err
    capsys.readouterr()
    assert eval_main(list(map(str, args))) == 0
    cached = capsys.readouterr()
    assert "2 already" in cached.out and "cells" not in cached.err and "0it" not in cached.err


# 7. ------------------------------------------------------------------ training stops
def test_training_saves_on_a_timer_too(tmp_path, monkeypatch):
    from rapac_rl.policies import checkpoint
    from rapac_rl.train import main
    from synthetic_demos import write_synthetic_demos

    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    saves = []
    real = checkpoint.save_checkpoint
    monkeypatch.setattr(checkpoint, "save_checkpoint",
                        lambda path, **kw: saves.append((Path(path).name, kw["train"]["step"])) or real(path, **kw))
    args = ["base", "--task", "kinetix/cartpole_thrust", "--demos", demos, "--steps", "3", "--batch-size", "8",
            "--no-progress", "--save-every", "1000"]
    assert main([*args, "--out", str(tmp_path / "slow"), "--save-minutes", "100"]) == 0
    assert saves == [("latest.pt", 3), ("final.pt", 3)]
    saves.clear()
    assert main([*args, "--out", str(tmp_path / "timed"), "--save-minutes", "0"]) == 0
    assert saves == [("latest.pt", 1), ("latest.pt", 2), ("latest.pt", 3), ("final.pt", 3)]


def test_ctrl_c_in_training_saves_and_the_resumed_run_continues_its_log(tmp_path):
    from rapac_rl.policies import read_checkpoint
    from rapac_rl.train import main as train
    from synthetic_demos import write_synthetic_demos

    demos = write_synthetic_demos(tmp_path / "demos", episodes=4)
    out = tmp_path / "base"
    log = out / "base" / "scalars" / "loss.csv"
    log.parent.mkdir(parents=True)
    log.write_text("50,9.0\n100,9.0\n")  # a run that stopped before its first checkpoint
    args = ["base", "--task", "kinetix/cartpole_thrust", "--demos", demos, "--out", out, "--batch-size", "8",
            "--log-every", "1", "--save-every", "100000", "--save-minutes", "100", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "rapac_rl.train", *map(str, args), "--steps", "100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=os.environ | {"PYTHONPATH": str(ROOT)})
    _, err = interrupt_when(proc, lambda: log.exists() and log.read_text().count("\n") >= 5)
    assert proc.returncode == 130 and "Traceback" not in err
    step = read_checkpoint(out / "latest.pt")["train"]["step"]
    assert err.strip().splitlines()[-1] == (
        f"interrupted at step {step} of 100000: saved {out / 'latest.pt'}; resume with: "
        f"python -m rapac_rl.train {' '.join(map(str, args))} --steps 100000")
    assert train([*map(str, args), "--steps", str(step + 3)]) == 0
    steps = [int(line.split(",")[0]) for line in log.read_text().splitlines()]
    assert steps == list(range(1, step + 4))


# 8. ------------------------------------------------------------------ --help
COMMANDS = ["rapac_rl.eval", "rapac_rl.train", "rapac_rl.demos", "rapac_rl.export", "rapac_rl.cli.kinetix_expert_eval",
            "rapac_rl.cli.robomimic_expert_eval", "rapac_rl.cli.kinetix_levels", "rapac_rl.cli.kinetix_pictures",
            "rapac_rl.envs.robomimic.record", "rapac_rl.serve", "rapac_rl.cli.latency_proxy",
            "rapac_rl.cli.kinetix_fidelity", "rapac_rl.cli.kinetix_reference_eval"]


@pytest.mark.parametrize("module", COMMANDS)
def test_help_names_the_command_and_loads_no_simulator_or_torch(module):
    code = ("import runpy, sys\nsys.argv = [%r, '--help']\ntry:\n    runpy.run_module(%r, run_name='__main__')\n"
            "except SystemExit:\n    pass\nprint('LOADED', *sorted({'torch', 'pymunk', 'robosuite'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code % (module, module)], capture_output=True, text=True,
                         env=os.environ | {"PYTHONPATH": str(ROOT)}, check=True).stdout
    assert out.startswith(f"usage: python -m {module} ")
    assert out.strip().splitlines()[-1] == "LOADED"


def test_help_lists_the_accepted_methods_and_ranges():
    eval_help = "".join(evaluate("--help").stdout.split())
    assert "naive,rtc,rtc-hard,a2c2,rapac,rapac-lora,rapac-target" in eval_help
    assert "naive,pending-aware,response-blind" in eval_help and "eachin0..K" in eval_help
    experts = " ".join(command("rapac_rl.cli.kinetix_expert_eval", "--help").stdout.split())
    for flag, text in (("--levels", "Kinetix levels"), ("--episodes", "episodes per level"), ("--seed", "seed + i")):
        assert flag in experts and text in experts


def test_protocol_4_keeps_the_kinetix_cells_of_levels_without_limited_motors():
    """The motor-fade fix (protocol 4) changes only the levels whose motors have joint limits."""
    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.envs.kinetix.builder import plan_scene
    from rapac_rl.envs.kinetix.scene import load_scene
    from rapac_rl.results import same_numbers

    for level in LEVELS:
        limited = any(m.limits is not None for m in plan_scene(load_scene(level)).motors)
        assert same_numbers(f"kinetix/{level}", 3, 4) is not limited, level
    assert same_numbers("robomimic/can", 2, 4) and not same_numbers("kinetix/cartpole_thrust", 2, 4)


def test_protocol_5_keeps_the_kinetix_cells_of_levels_without_thrusters():
    """The thrust fix (protocol 5) changes only the levels with thrusters."""
    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.envs.kinetix.scene import load_scene
    from rapac_rl.results import same_numbers

    for level in LEVELS:
        thrusted = bool(load_scene(level).thrusters)
        assert same_numbers(f"kinetix/{level}", 4, 5) is not thrusted, level
    assert same_numbers("robomimic/can", 2, 5) and same_numbers("kinetix/h17_unicycle", 3, 5)
    assert not same_numbers("kinetix/grasp_easy", 3, 5)


def test_protocol_6_keeps_the_kinetix_cells_of_levels_without_welded_motors_or_start_gaps():
    """Fixes 7 and 8 (protocol 6) change only the levels with a motor on a welded shape or a
    revolute gap in their file's start state."""
    import numpy as np

    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.envs.kinetix.batch import pivot_gaps
    from rapac_rl.envs.kinetix.builder import START_GAP_TOLERANCE, plan_scene
    from rapac_rl.envs.kinetix.scene import load_scene
    from rapac_rl.results import same_numbers

    for level in LEVELS:
        scene = load_scene(level)
        plan = plan_scene(scene)
        welded = any(j.motor is not None and plan.body_of_shape[i] >= 0
                     and len(plan.dynamic_members[plan.body_of_shape[i]]) > 1
                     for j in scene.joints for i in (j.a, j.b))
        stored = {"position": np.array([[b.position for b in scene.bodies]]),
                  "angle": np.array([[b.rotation for b in scene.bodies]])}
        gaps = pivot_gaps(scene, stored)
        gapped = gaps.size > 0 and gaps.max() >= START_GAP_TOLERANCE
        assert same_numbers(f"kinetix/{level}", 5, 6) is not (welded or gapped), level
    assert same_numbers("kinetix/mjc_swimmer", 4, 6) and not same_numbers("kinetix/h17_unicycle", 3, 6)
