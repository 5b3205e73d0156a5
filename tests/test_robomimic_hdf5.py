"""robomimic-layout HDF5: writer, reader, masks, resume after an interrupted demo."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import torch

from rapac_rl.data.robomimic_hdf5 import DemoWriter, default_obs_keys, load_robomimic_hdf5

SIZES = {"object": 14, "robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2}
ENV_ARGS = {"env_name": "PickPlaceCan", "type": 1, "env_kwargs": {}}


def fake_demo(T: int, fill: float) -> dict:
    obs = {k: np.full((T, n), fill) for k, n in SIZES.items()}
    nxt = {k: v + 1 for k, v in obs.items()}
    return dict(obs=obs, next_obs=nxt, actions=np.full((T, 7), fill),
                rewards=np.eye(T)[-1], states=np.full((T, 71), fill))


def test_round_trip_masks_and_attributes(tmp_path):
    path = tmp_path / "demo.hdf5"
    with DemoWriter(path, ENV_ARGS) as writer:
        for i in range(12):
            writer.add(fake_demo(3 + i, float(i)), model_file="<mujoco/>", seed=i)
    with h5py.File(path, "r") as f:
        assert f["data"].attrs["total"] == sum(3 + i for i in range(12))
        assert json.loads(f["data"].attrs["env_args"])["env_name"] == "PickPlaceCan"
        assert f["data/demo_4"].attrs["num_samples"] == 7
        assert f["data/demo_4"].attrs["model_file"] == "<mujoco/>"
        assert [n.decode() for n in f["mask/valid"][()]] == ["demo_9"]
        assert len(f["mask/train"]) == 11
    steps = load_robomimic_hdf5(path, states=True)
    assert steps.shape[0] == sum(3 + i for i in range(12))
    assert steps["observation"].shape[-1] == 23
    assert steps["observation"].dtype == torch.float32
    demo4 = steps[steps["episode"] == 4]
    assert torch.all(demo4["action"] == 4.0) and torch.all(demo4["next", "observation"] == 5.0)
    assert demo4["step"].tolist() == list(range(7))
    assert demo4["next", "done"][:, 0].tolist() == [False] * 6 + [True]
    assert demo4["sim_state"].shape == (7, 71)
    valid = load_robomimic_hdf5(path, filter_key="valid")
    assert valid["episode"].unique().tolist() == [9]
    two = load_robomimic_hdf5(path, obs_keys=["robot0_eef_pos"], filter_key="train")
    assert two["observation"].shape[-1] == 3 and "object" not in two.keys()


def test_resume_drops_an_incomplete_demo(tmp_path):
    path = tmp_path / "demo.hdf5"
    with DemoWriter(path, ENV_ARGS) as writer:
        writer.add(fake_demo(4, 0.0), model_file="")
    with h5py.File(path, "a") as f:  # a demo cut off before its num_samples attribute
        f["data"].create_group("demo_1").create_dataset("actions", data=np.zeros((2, 7)))
    with pytest.raises(KeyError):
        load_robomimic_hdf5(path, filter_key="missing")
    with DemoWriter(path, ENV_ARGS) as writer:
        assert len(writer) == 1
        assert writer.add(fake_demo(5, 1.0), model_file="") == "demo_1"
    steps = load_robomimic_hdf5(path)
    assert steps.shape[0] == 9 and steps["episode"].unique().tolist() == [0, 1]


def test_reads_real_robomimic_layout(tmp_path):
    """A file as robomimic writes it: extra obs keys, float64, int dones, no extra attrs."""
    path = tmp_path / "low_dim.hdf5"
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "TwoArmTransport", "type": 1})
        data.attrs["total"] = 5
        g = data.create_group("demo_0")
        g.attrs["num_samples"] = 5
        sizes = {"object": 41, "robot0_joint_pos": 7}
        for r in range(2):
            sizes.update({f"robot{r}_eef_pos": 3, f"robot{r}_eef_quat": 4,
                          f"robot{r}_gripper_qpos": 2})
        for part in ("obs", "next_obs"):
            for key, n in sizes.items():
                g.create_dataset(f"{part}/{key}", data=np.random.rand(5, n))
        g.create_dataset("actions", data=np.random.rand(5, 14))
        g.create_dataset("rewards", data=np.zeros(5))
        g.create_dataset("dones", data=np.array([0, 0, 0, 0, 1]))
        g.create_dataset("states", data=np.zeros((5, 115)))
        f.create_dataset("mask/train", data=np.array([b"demo_0"]))
    steps = load_robomimic_hdf5(path, filter_key="train")
    assert default_obs_keys("TwoArmTransport")[0] == "object"
    assert steps["observation"].shape == (5, 59) and "robot0_joint_pos" not in steps.keys()
    assert steps["action"].shape == (5, 14) and steps["next", "done"][-1].item()
