"""Appends episodes to an HDF5 file in robomimic's dataset layout.

Layout: ``data`` (attributes ``total``: steps over all demos, ``env_args``: JSON), one
group ``data/demo_<i>`` per demo (attributes ``num_samples``, ``model_file``: the MuJoCo
XML; datasets ``actions``, ``rewards``, ``dones``, ``states``; groups ``obs/<key>`` and
``next_obs/<key>``), and ``mask/train``, ``mask/valid``: demo names, every tenth demo
(``demo_9``, ``demo_19``, ...) in ``valid``. ``dones`` is 1 at each demo's last step.

The file is flushed after every demo, and a demo counts only once its ``num_samples``
attribute (written last) is there: :class:`DemoWriter` drops an incomplete last demo
when it reopens a file, so an interrupted recording resumes where it stopped.

Example:
    >>> import tempfile, numpy as np
    >>> path = tempfile.mkdtemp() + "/demo.hdf5"
    >>> steps = {"obs": {"object": np.zeros((3, 14))}, "next_obs": {"object": np.zeros((3, 14))},
    ...          "actions": np.zeros((3, 7)), "rewards": np.array([0., 0., 1.]),
    ...          "states": np.zeros((3, 71))}
    >>> with DemoWriter(path, env_args={"env_name": "PickPlaceCan"}) as writer:
    ...     writer.add(steps, model_file="<mujoco/>")
    ...     len(writer)
    'demo_0'
    1
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

VALID_EVERY = 10


def demo_index(name: str) -> int:
    """``"demo_12"`` -> 12."""
    return int(name.rsplit("_", 1)[1])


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
