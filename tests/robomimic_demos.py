"""A tiny robomimic-layout HDF5 file of smooth synthetic Can-shaped demos (no robosuite needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rapac_rl.data.robomimic_hdf5 import DemoWriter

SIZES = {"object": 14, "robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2}
OBS_DIM, ACTION_DIM = sum(SIZES.values()), 7
ENV_ARGS = {"env_name": "PickPlaceCan", "type": 1, "env_kwargs": {}}


def synthetic_demo(rng: np.random.Generator, length: int) -> dict:
    """Observations on a phase circle; actions follow the phase (so they are predictable from two frames)."""
    phase = rng.uniform(0, 2 * np.pi) + rng.uniform(0.1, 0.3) * np.arange(length + 1)
    features = np.stack([np.sin(phase * (1 + i % 3)) for i in range(OBS_DIM)], -1)
    obs, nxt, start = {}, {}, 0
    for key, size in SIZES.items():
        obs[key], nxt[key] = features[:-1, start:start + size], features[1:, start:start + size]
        start += size
    actions = np.stack([np.cos(phase[1:] + 0.5 * i) for i in range(ACTION_DIM)], -1)
    rewards = np.zeros(length)
    rewards[-1] = 1
    return {"obs": obs, "next_obs": nxt, "actions": actions, "rewards": rewards, "states": np.zeros((length, 71))}


def write_tiny_hdf5(path, demos: int = 4, seed: int = 0, env_args: dict | None = None) -> str:
    """Writes ``demos`` demos of 20-30 steps to ``path``; returns it as a string."""
    rng = np.random.default_rng(seed)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with DemoWriter(path, env_args or ENV_ARGS) as writer:
        for _ in range(demos):
            writer.add(synthetic_demo(rng, int(rng.integers(20, 31))), model_file="<mujoco/>")
    return str(path)
