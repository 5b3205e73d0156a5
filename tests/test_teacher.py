"""Teacher episodes: a base's own deterministic episodes as demonstrations, labels a function of the state, replayable."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

import rapac_rl.cli.demos as demos
from rapac_rl.data import load_demos, read_metadata
from rapac_rl.policies.checkpoint import file_hash

TASK = "kinetix/cartpole_thrust"


@pytest.fixture(scope="module")
def teacher(untrained_cartpole_base):
    return untrained_cartpole_base


@pytest.fixture(scope="module")
def recorded(teacher, tmp_path_factory):
    out = tmp_path_factory.mktemp("teacher_demos")
    demos.main([TASK, "--chunk", "1", "--teacher", str(teacher), "--episodes", "2", "--out", str(out / "folder"),
                "--save-record", str(out / "teacher.npz")])
    return out


def test_every_label_is_the_teachers_action_at_that_state(teacher, recorded):
    from rapac_rl.cli.kinetix_demos import base_actor

    data, meta = load_demos(recorded / "folder")
    assert meta["expert"] == {"name": "teacher", "checkpoint": str(teacher), "sha256": file_hash(teacher),
                              "noise_scale": 0.0, "execute": 1}
    actor = base_actor(str(teacher), "cartpole_thrust", 0.0)
    chunks = actor(TensorDict(observation=data["observation"], batch_size=[data.shape[0]]))["action_chunk"]
    assert torch.allclose(data["planned_action"], chunks[:, 0], atol=1e-5)
    # the env applied them with its own action noise on top
    assert not torch.allclose(data["action"], data["planned_action"])


def test_a_teacher_record_replays_bit_for_bit_without_the_teacher(teacher, recorded, tmp_path):
    moved = tmp_path / "elsewhere.pt"
    teacher.rename(moved)
    try:
        demos.main([TASK, "--out", str(tmp_path / "replayed"), "--from-record", str(recorded / "teacher.npz")])
    finally:
        moved.rename(teacher)
    original, meta = load_demos(recorded / "folder")
    replayed, meta_replayed = load_demos(tmp_path / "replayed")
    assert set(original.keys()) == set(replayed.keys())
    for key in original.keys():
        assert torch.equal(original[key], replayed[key]), key
    assert meta_replayed["expert"] == meta["expert"]


def test_bad_teacher_input_is_refused_by_name(teacher, tmp_path):
    with pytest.raises(SystemExit, match="--teacher .*missing.pt"):
        demos.main([TASK, "--teacher", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "a")])
    with pytest.raises(SystemExit, match="does not combine with --samples"):
        demos.main([TASK, "--teacher", str(teacher), "--samples", "8", "--out", str(tmp_path / "b")])
    with pytest.raises(SystemExit, match="--teacher-execute applies to --teacher runs only"):
        demos.main([TASK, "--teacher-execute", "4", "--out", str(tmp_path / "c")])
    # a folder of the expert's own episodes is not extended with a teacher's
    demos.main([TASK, "--chunk", "1", "--samples", "8", "--horizon", "8", "--episodes", "1", "--out", str(tmp_path / "own")])
    with pytest.raises(SystemExit, match="another level, seed, expert"):
        demos.main([TASK, "--teacher", str(teacher), "--episodes", "2", "--out", str(tmp_path / "own")])
    assert read_metadata(tmp_path / "own")["episodes"] == 1  # nothing already written is lost
