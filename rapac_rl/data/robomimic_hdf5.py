"""Reads datasets in robomimic's HDF5 layout: this project's recordings and robomimic's own.

:func:`load_robomimic_hdf5` flattens the demos into one TensorDict of steps ``[T]``:

=====================  ==============  ======================================================
key                    shape, dtype    meaning
=====================  ==============  ======================================================
observation            [T, O] float32  ``obs_keys`` concatenated in order
<key>                  [T, k] float32  each observation key on its own
("next", ...)          as above        the same from ``next_obs`` where the file has it
action                 [T, A] float32  ``actions``
("next", "reward")     [T, 1] float32  ``rewards``
("next", "done")       [T, 1] bool     ``dones``
episode, step          [T] int64       demo index (``demo_<i>`` -> i) and step in the demo
sim_state              [T, S] float64  ``states`` (with ``states=True``)
=====================  ==============  ======================================================

``obs_keys`` defaults to robomimic's low-dim keys of the file's task (read from
``env_args``: ``object`` then each robot's eef position, eef quaternion and gripper
qpos, as :mod:`rapac_rl.envs.robomimic` builds ``"observation"``). ``filter_key`` picks
the demos listed in ``mask/<filter_key>`` (e.g. ``"train"``, ``"valid"``). Raw robomimic
downloads without ``obs`` groups (``demo.hdf5``) must go through robomimic's
``dataset_states_to_obs`` first.

Example:
    >>> import tempfile, numpy as np
    >>> from rapac_rl.envs.robomimic.writer import DemoWriter
    >>> path = tempfile.mkdtemp() + "/demo.hdf5"
    >>> obs = {"object": np.zeros((3, 14)), "robot0_eef_pos": np.zeros((3, 3)),
    ...        "robot0_eef_quat": np.zeros((3, 4)), "robot0_gripper_qpos": np.zeros((3, 2))}
    >>> with DemoWriter(path, env_args={"env_name": "PickPlaceCan"}) as w:
    ...     _ = w.add(dict(obs=obs, next_obs=obs, actions=np.zeros((3, 7)),
    ...                    rewards=np.zeros(3), states=np.zeros((3, 71))), model_file="")
    >>> steps = load_robomimic_hdf5(path)
    >>> steps["observation"].shape, steps["next", "done"].sum().item()
    (torch.Size([3, 23]), 1)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import h5py
import numpy as np
import torch
from tensordict import TensorDict

# robomimic's low-dim keys per robosuite env name ("object" is robosuite's object-state)
_ROBOT = ("eef_pos", "eef_quat", "gripper_qpos")
_ROBOTS = {"PickPlaceCan": 1, "NutAssemblySquare": 1, "TwoArmTransport": 2}


def default_obs_keys(env_name: str) -> list[str] | None:
    """robomimic's low-dim keys for ``env_name``, or None for an unknown task."""
    robots = _ROBOTS.get(env_name)
    if robots is None:
        return None
    return ["object"] + [f"robot{r}_{name}" for r in range(robots) for name in _ROBOT]


def demo_names(file: h5py.File, filter_key: str | None = None) -> list[str]:
    """The demos of ``file`` (or of ``mask/<filter_key>``), in index order."""
    if filter_key is None:
        names = list(file["data"])
    elif f"mask/{filter_key}" in file:
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in file[f"mask/{filter_key}"][()]]
    else:
        raise KeyError(f"no mask/{filter_key}; the file has {sorted(file.get('mask', {}))}")
    return sorted(names, key=lambda n: int(n.rsplit("_", 1)[1]))


def env_args(path: str | Path) -> dict:
    """The ``env_args`` JSON of a file (``{}`` if it has none)."""
    with h5py.File(path, "r") as file:
        raw = file["data"].attrs.get("env_args")
    return json.loads(raw) if raw is not None else {}


def _obs(group: h5py.Group, keys: Sequence[str]) -> dict[str, torch.Tensor]:
    out = {}
    for key in keys:
        value = torch.from_numpy(np.asarray(group[key], dtype=np.float32))
        out[key] = value.reshape(value.shape[0], -1)
    out["observation"] = torch.cat([out[key] for key in keys], dim=-1)
    return out


def load_robomimic_hdf5(path: str | Path, obs_keys: Sequence[str] | None = None,
                        filter_key: str | None = None, states: bool = False) -> TensorDict:
    """The steps of every demo in ``path`` (or in ``mask/<filter_key>``) as a TensorDict."""
    with h5py.File(path, "r") as file:
        if obs_keys is None:
            name = json.loads(file["data"].attrs.get("env_args", "{}")).get("env_name", "")
            obs_keys = default_obs_keys(name)
        parts = []
        for demo in demo_names(file, filter_key):
            group = file[f"data/{demo}"]
            if "obs" not in group:
                raise ValueError(f"{path}: {demo} has no obs group; extract observations with "
                                 "robomimic's dataset_states_to_obs first")
            keys = list(obs_keys) if obs_keys is not None else sorted(group["obs"])
            T = int(group["actions"].shape[0])
            rewards = np.asarray(group["rewards"], dtype=np.float32).reshape(T, 1)
            dones = np.asarray(group["dones"]).reshape(T, 1).astype(bool)
            nxt = {"reward": torch.from_numpy(rewards), "done": torch.from_numpy(dones)}
            if "next_obs" in group:
                nxt.update(_obs(group["next_obs"], keys))
            td = dict(**_obs(group["obs"], keys), next=nxt,
                      action=torch.from_numpy(np.asarray(group["actions"], dtype=np.float32)),
                      episode=torch.full((T,), int(demo.rsplit("_", 1)[1])),
                      step=torch.arange(T))
            if states:
                td["sim_state"] = torch.from_numpy(np.asarray(group["states"], dtype=np.float64))
            parts.append(TensorDict(td, batch_size=[T]))
    if not parts:
        raise ValueError(f"{path}: no demos" + (f" in mask/{filter_key}" if filter_key else ""))
    return torch.cat(parts)
