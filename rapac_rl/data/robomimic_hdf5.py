"""Datasets in robomimic's HDF5 layout: :class:`DemoWriter` appends demos, :func:`load_robomimic_hdf5` reads them.

Layout: ``data`` (attributes ``total``: steps over all demos, ``env_args``: JSON), one
group ``data/demo_<i>`` per demo (attributes ``num_samples``, ``model_file``: the MuJoCo
XML; datasets ``actions``, ``rewards``, ``dones``, ``states``; groups ``obs/<key>`` and
``next_obs/<key>``), and ``mask/train``, ``mask/valid``: demo names, every tenth demo
(``demo_9``, ``demo_19``, ...) in ``valid``. ``dones`` is 1 at each demo's last step.

The writer flushes the file after every demo, and a demo counts only once its
``num_samples`` attribute (written last) is there: :class:`DemoWriter` drops an incomplete
last demo when it reopens a file, so an interrupted recording resumes where it stopped.

The reader takes this project's recordings and robomimic's own low-dim datasets;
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
``env_args``; :mod:`rapac_rl.data.robomimic_low_dim`, the keys the robosuite env builds
``"observation"`` from). ``filter_key`` picks the demos listed in ``mask/<filter_key>``
(e.g. ``"train"``, ``"valid"``). Raw robomimic downloads without ``obs`` groups
(``demo.hdf5``) must go through robomimic's ``dataset_states_to_obs`` first. h5py comes
with the optional extra ``[robomimic]``.

Example:
    >>> import tempfile, numpy as np
    >>> path = tempfile.mkdtemp() + "/demo.hdf5"
    >>> obs = {"object": np.zeros((3, 14)), "robot0_eef_pos": np.zeros((3, 3)),
    ...        "robot0_eef_quat": np.zeros((3, 4)), "robot0_gripper_qpos": np.zeros((3, 2))}
    >>> with DemoWriter(path, env_args={"env_name": "PickPlaceCan"}) as writer:
    ...     writer.add(dict(obs=obs, next_obs=obs, actions=np.zeros((3, 7)), rewards=np.array([0., 0., 1.]),
    ...                     states=np.zeros((3, 71))), model_file="<mujoco/>")
    ...     len(writer)
    'demo_0'
    1
    >>> steps = load_robomimic_hdf5(path)
    >>> steps["observation"].shape, steps["next", "done"].sum().item()
    (torch.Size([3, 23]), 1)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from tensordict import TensorDict

from rapac_rl.data.robomimic_low_dim import LOW_DIM, task_of_env
from rapac_rl.extras import extra_required

with extra_required("robomimic"):
    import h5py

VALID_EVERY = 10


def demo_index(name: str) -> int:
    """``"demo_12"`` -> 12."""
    return int(name.rsplit("_", 1)[1])


def default_obs_keys(env_name: str) -> list[str] | None:
    """robomimic's low-dim keys for ``env_name``, or None for an unknown task."""
    task = task_of_env(env_name)
    return None if task is None else [key for key, _ in LOW_DIM[task].obs_keys]


def demo_names(file: h5py.File, filter_key: str | None = None) -> list[str]:
    """The demos of ``file`` (or of ``mask/<filter_key>``), in index order."""
    if filter_key is None:
        names = list(file["data"])
    elif f"mask/{filter_key}" in file:
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in file[f"mask/{filter_key}"][()]]
    else:
        raise KeyError(f"no mask/{filter_key}; the file has {sorted(file.get('mask', {}))}")
    return sorted(names, key=demo_index)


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
                      episode=torch.full((T,), demo_index(demo)),
                      step=torch.arange(T))
            if states:
                td["sim_state"] = torch.from_numpy(np.asarray(group["states"], dtype=np.float64))
            parts.append(TensorDict(td, batch_size=[T]))
    if not parts:
        raise ValueError(f"{path}: no demos" + (f" in mask/{filter_key}" if filter_key else ""))
    return torch.cat(parts)


class DemoWriter:
    """Opens (or creates) ``path`` for appending demos; use it as a context manager."""

    def __init__(self, path: str | Path, env_args: dict[str, Any]):
        self.file = h5py.File(path, "a")
        self.data = self.file.require_group("data")
        for name in [n for n in self.data if "num_samples" not in self.data[n].attrs]:
            del self.data[name]  # an interrupted write
        self.data.attrs["env_args"] = json.dumps(env_args)
        self._update_totals()

    @property
    def demos(self) -> list[str]:
        return sorted(self.data, key=demo_index)

    def __len__(self) -> int:
        return len(self.data)

    def add(self, steps: dict[str, Any], model_file: str, **attrs: Any) -> str:
        """Writes one demo and returns its name.

        ``steps`` holds ``obs`` and ``next_obs`` (dicts of [T, ...] arrays), ``actions``,
        ``rewards`` and ``states``; ``dones`` defaults to 1 at the last step.
        """
        name = f"demo_{demo_index(self.demos[-1]) + 1 if len(self) else 0}"
        group = self.data.create_group(name)
        T = len(steps["actions"])
        dones = steps.get("dones")
        if dones is None:
            dones = np.zeros(T, dtype=np.int64)
            dones[-1] = 1
        for key in ("actions", "rewards", "states"):
            group.create_dataset(key, data=np.asarray(steps[key]))
        group.create_dataset("dones", data=np.asarray(dones))
        for part in ("obs", "next_obs"):
            for key, value in steps[part].items():
                group.create_dataset(f"{part}/{key}", data=np.asarray(value))
        group.attrs["model_file"] = model_file
        for key, value in attrs.items():
            group.attrs[key] = value
        group.attrs["num_samples"] = T  # last: marks the demo complete
        self._update_totals()
        self.file.flush()
        return name

    def set_attrs(self, **attrs: Any) -> None:
        """Sets attributes on the ``data`` group (flushed)."""
        for key, value in attrs.items():
            self.data.attrs[key] = value
        self.file.flush()

    def _update_totals(self) -> None:
        demos = self.demos
        self.data.attrs["total"] = int(sum(self.data[n].attrs["num_samples"] for n in demos))
        mask = self.file.require_group("mask")
        valid = [n for n in demos if demo_index(n) % VALID_EVERY == VALID_EVERY - 1]
        split = {"valid": valid, "train": [n for n in demos if n not in valid]}
        for key, names in split.items():
            if key in mask:
                del mask[key]
            mask.create_dataset(key, data=np.array(names, dtype="S"))

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> "DemoWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["DemoWriter", "VALID_EVERY", "default_obs_keys", "demo_index", "demo_names", "env_args",
           "load_robomimic_hdf5"]
