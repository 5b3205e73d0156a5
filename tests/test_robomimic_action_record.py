"""RoboMimic action records: the committed ones replay bit for bit, a tampered one is refused."""

from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("robosuite")

from rapac_rl.envs.robomimic.action_record import (  # noqa: E402
    load_action_record,
    replay_action_record,
    save_action_record,
    state_digest,
)
from rapac_rl.cli.robomimic_demos import record  # noqa: E402

RECORDS = Path(__file__).parents[1] / "demo_records" / "robomimic"


@pytest.mark.parametrize("task", ["can", "square", "transport"])
def test_committed_record_replays_bit_for_bit(task, tmp_path):
    path = RECORDS / f"{task}.npz"
    if not path.exists():
        pytest.skip(f"{path} is not committed yet")
    demos, meta = load_action_record(path)
    assert meta["task"] == task and len(demos) == 200
    out = tmp_path / f"{task}.hdf5"
    assert replay_action_record(path, out, first=1, progress=False) == 1
    with h5py.File(out, "r") as f:
        states = f["data/demo_0/states"][:]
        assert state_digest(states) == demos[0]["state_sha256"]
        assert f["data/demo_0"].attrs["seed"] == demos[0]["seed"]
        assert f["data"].attrs["next_episode"] == demos[0]["seed"] - meta["seed"] + 1


def test_record_save_and_replay_rebuild_the_file(tmp_path):
    recorded = tmp_path / "can.hdf5"
    assert record("can", 2, recorded, seed=3, progress=False) == 2
    path = save_action_record(recorded, tmp_path / "can.npz")
    replayed = tmp_path / "replayed.hdf5"
    assert replay_action_record(path, replayed, progress=False) == 2
    with h5py.File(recorded, "r") as a, h5py.File(replayed, "r") as b:
        for name in ("demo_0", "demo_1"):
            for key in ("actions", "states", "rewards", "dones", "obs/object", "next_obs/robot0_eef_pos"):
                np.testing.assert_array_equal(a["data"][name][key][:], b["data"][name][key][:])
            assert a["data"][name].attrs["seed"] == b["data"][name].attrs["seed"]
        assert a["data"].attrs["next_episode"] == b["data"].attrs["next_episode"]


def test_tampered_record_names_the_demo(tmp_path):
    recorded = tmp_path / "can.hdf5"
    record("can", 1, recorded, seed=5, progress=False)
    path = save_action_record(recorded, tmp_path / "can.npz")
    with np.load(path) as f:
        fields = {key: f[key] for key in f.files}
    fields["action"][40, 0] += 0.5
    np.savez(tmp_path / "tampered.npz", **fields)
    with pytest.raises(RuntimeError, match="seed 5 .*replays to other states"):
        replay_action_record(tmp_path / "tampered.npz", tmp_path / "out.hdf5", progress=False)


def test_record_refuses_a_file_of_another_seed(tmp_path):
    recorded = tmp_path / "can.hdf5"
    record("can", 1, recorded, seed=0, progress=False)
    with pytest.raises(SystemExit, match="--seed 1"):
        record("can", 2, recorded, seed=1, progress=False)
