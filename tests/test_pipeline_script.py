"""scripts/pipeline.sh end to end at toy scale: replayed demos, two lanes, float16 exports, every cell evaluated."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import rapac_rl.demos as demos
from rapac_rl.policies.checkpoint import save_checkpoint

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_pipeline_in_two_lanes_replays_the_record_and_fills_every_cell(tmp_path):
    record = tmp_path / "records" / "kinetix" / "cartpole_thrust.npz"
    demos.main(["kinetix/cartpole_thrust", "--chunk", "1", "--samples", "8", "--horizon", "8",
                "--episodes", "2", "--out", str(tmp_path / "planned"), "--save-record", str(record)])
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RECORDS": str(tmp_path / "records"),
           "DEMOS": str(tmp_path / "demos"), "CKPTS": str(tmp_path / "ckpts"),
           "RESULTS": str(tmp_path / "results"), "BASE_STEPS": "2", "STEPS": "2",
           "EVAL_EPISODES": "2", "NUM_ENVS": "2", "JOBS": "2", "PRETRAINED": str(tmp_path / "pretrained"),
           "HALF": "1"}
    done = subprocess.run([str(ROOT / "scripts" / "pipeline.sh"), "kinetix/cartpole_thrust", "0"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=2400)
    assert done.returncode == 0, done.stderr[-3000:]
    meta = json.loads((tmp_path / "demos" / "cartpole_thrust" / "metadata.json").read_text())
    assert meta["episodes"] == 2  # the record's count, not the default 500
    seed_dir = tmp_path / "ckpts" / "kinetix_cartpole_thrust" / "seed0"
    exported = tmp_path / "pretrained" / "kinetix_cartpole_thrust" / "seed0"
    for trained in ("base", "rapac", "a2c2", "rapac-lora", "rapac-target"):
        assert (seed_dir / trained / "final.pt").is_file(), trained
        weights = torch.load(exported / trained / "final.pt", weights_only=True)["state"]
        assert {t.dtype for t in weights.values() if t.numel() >= 1024} == {torch.float16}, trained
    base_hash = torch.load(exported / "base" / "final.pt", weights_only=True)["hash"]
    assert torch.load(exported / "rapac" / "final.pt", weights_only=True)["base"]["hash"] == base_hash
    records = json.loads((tmp_path / "results" / "results.json").read_text())
    cells = {(r["method"], r["delay"]) for r in records}
    methods = ("naive", "rtc", "a2c2", "rapac", "rapac-lora", "rapac-target", "rapac-bypass", "rapac-bypass-d0")
    assert cells == {(m, d) for m in methods for d in range(5)}
    assert len(records) == len(cells)  # no cell evaluated twice by the two lanes


def test_methods_must_be_the_pipelines_own_before_anything_runs(tmp_path):
    env = {**os.environ, "METHODS": "naive,rtc-hard", "DEMOS": str(tmp_path / "demos"),
           "RECORDS": str(tmp_path / "records")}
    done = subprocess.run([str(ROOT / "scripts" / "pipeline.sh"), "kinetix/cartpole_thrust"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert ("error: METHODS names rtc-hard, not one of: naive rtc a2c2 rapac rapac-lora rapac-target "
            "rapac-bypass rapac-bypass-d0") in done.stderr
    assert not (tmp_path / "demos").exists()


def test_kinetix_protocol3_helps_and_refuses_a_level_without_a_record(tmp_path):
    script = str(ROOT / "scripts" / "kinetix_protocol3.sh")
    shown = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "RERECORD" in shown.stdout
    refused = subprocess.run([script, "no_such_level"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2
    assert "no record demo_records/kinetix/no_such_level.npz" in refused.stderr


def test_kinetix_protocol3_refuses_a_committed_base_of_other_steps(tmp_path):
    (tmp_path / "demo_records" / "kinetix").mkdir(parents=True)
    (tmp_path / "demo_records" / "kinetix" / "catapult.npz").touch()
    base = tmp_path / "pretrained" / "kinetix_catapult" / "seed0" / "base"
    base.mkdir(parents=True)
    save_checkpoint(base / "final.pt", kind="base", task="kinetix/catapult", spec={}, state={},
                    train={"args": {"steps": 8000}})
    script = str(ROOT / "scripts" / "kinetix_protocol3.sh")
    refused = subprocess.run([script, "catapult", "0"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2
    assert "was trained for 8000 steps, not the 32000" in refused.stderr
    assert "git rm -r pretrained/kinetix_catapult/seed0" in refused.stderr
    other_seeds = subprocess.run([script, "catapult", "1"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                                 env=os.environ | {"COMMIT": "0"})
    assert "was trained for" not in other_seeds.stderr


def test_kinetix_teacher_helps_and_refuses_a_seed0_not_trained_on_the_teachers_demonstrations(tmp_path):
    script = str(ROOT / "scripts" / "kinetix_teacher.sh")
    shown = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "TEACHER_EPISODES" in shown.stdout
    refused = subprocess.run([script, "no_such_level"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "no record demo_records/kinetix/no_such_level.npz" in refused.stderr
    (tmp_path / "demo_records" / "kinetix").mkdir(parents=True)
    (tmp_path / "demo_records" / "kinetix" / "catapult.npz").touch()
    base = tmp_path / "pretrained" / "kinetix_catapult" / "seed0" / "base"
    base.mkdir(parents=True)
    save_checkpoint(base / "final.pt", kind="base", task="kinetix/catapult", spec={}, state={},
                    train={"args": {"demos": "data/demos_p3/catapult"}})
    refused = subprocess.run([script, "catapult", "0"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert refused.returncode == 2
    assert "was trained on data/demos_p3/catapult, not the teacher's demonstrations" in refused.stderr
    assert "git mv pretrained/kinetix_catapult/seed0/base/final.pt pretrained/kinetix_catapult/teacher/final.pt" in refused.stderr


def test_kinetix_teacher_rounds_helps_and_refuses_bad_rounds_and_a_missing_teacher(tmp_path):
    script = str(ROOT / "scripts" / "kinetix_teacher_rounds.sh")
    shown = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "EPISODES [500]" in shown.stdout
    refused = subprocess.run([script, "catapult", "two"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "ROUNDS must be a positive integer, not two" in refused.stderr
    refused = subprocess.run([script, "catapult"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "no teacher pretrained/kinetix_catapult/teacher/final.pt" in refused.stderr


@pytest.mark.slow
def test_kinetix_teacher_rounds_make_each_student_the_next_teacher(tmp_path):
    demos.main(["kinetix/cartpole_thrust", "--chunk", "1", "--samples", "8", "--horizon", "8",
                "--episodes", "2", "--out", str(tmp_path / "expert")])
    teacher = tmp_path / "pretrained" / "kinetix_cartpole_thrust" / "teacher"
    subprocess.run(["python", "-m", "rapac_rl.train", "base", "--task", "kinetix/cartpole_thrust", "--demos",
                    str(tmp_path / "expert"), "--steps", "2", "--out", str(teacher), "--no-progress"],
                   cwd=tmp_path, check=True, capture_output=True, timeout=300,
                   env={**os.environ, "PYTHONPATH": str(ROOT)})
    env = {**os.environ, "PYTHONPATH": str(ROOT), "EPISODES": "2", "STEPS": "2", "EVAL_EPISODES": "2", "COMMIT": "0",
           "SUCCESSFUL_ONLY": "0"}
    done = subprocess.run([str(ROOT / "scripts" / "kinetix_teacher_rounds.sh"), "cartpole_thrust", "2"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=2400)
    assert done.returncode == 0, done.stderr[-2000:]
    results = tmp_path / "results" / "kinetix_teacher_rounds" / "cartpole_thrust"
    second = dict(np.load(results / "round2.npz"))
    assert json.loads(str(second["metadata"]))["expert"]["checkpoint"] == \
        "pretrained/levers/teacher_rounds/cartpole_thrust_round1/kinetix_cartpole_thrust/seed0/base/final.pt"
    for round_ in (1, 2):
        for kind, noise_scale in (("student", 1.0), ("teacher", 0.0)):
            (cell,) = json.loads((results / f"round{round_}_{kind}" / "results.json").read_text())
            assert (cell["episodes"], cell["noise_scale"]) == (2, noise_scale)
