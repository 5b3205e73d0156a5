"""Action records: a Kinetix demonstration folder kept as the expert's planned actions alone.

The MPPI expert is costly (hours for some levels) but the env is deterministic: an
episode is fixed by its seed (which also seeds the env's action noise) and the planned
actions the env was given. A record keeps just those, about 24 bytes per step, in one
``.npz`` (``planned_action`` [T, 6] float32, ``episode`` and ``steps`` [E] int64, and
``metadata``, the folder's metadata as JSON), small enough to commit; ``python -m
rapac_rl.demos ... --from-record`` replays it into the full folder and checks every
episode's length and outcome against the record's. Records load without pickle.

A record of DAgger episodes (:mod:`rapac_rl.experts.dagger`) also keeps ``given_action``, the
learner's actions: those are what its replay gives the env, and ``planned_action`` holds the
expert's labels, which the replay copies from the record.

Example:
    >>> import tempfile, numpy as np
    >>> from rapac_rl.data.demos import add_chunk
    >>> folder = tempfile.mkdtemp()
    >>> ep = {"observation": np.zeros((3, 4), np.float32), "action": np.zeros((3, 6), np.float32),
    ...       "planned_action": np.ones((3, 6), np.float32), "reward": np.array([0., 0., 1.]),
    ...       "done": np.array([False, False, True]), "success": np.array([False, False, True])}
    >>> meta = add_chunk(folder, new_metadata("cartpole_thrust", 0, 1, expert={}), {0: ep})
    >>> path = save_record(folder, folder + "/cartpole_thrust.npz")
    >>> actions, meta = load_record(path)
    >>> actions[0].shape, meta["episode_success"]
    ((3, 6), {'0': True})
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rapac_rl.atomic_files import atomic_write
from .demos import load_demos, new_metadata

RUN_FIELDS = ("level", "seed", "episodes_requested", "expert", "learner", "action_noise", "max_steps")


def save_record(folder: str | Path, path: str | Path) -> Path:
    """Writes the record of demonstration ``folder`` to ``path`` (atomically); returns it."""
    demos, meta = load_demos(folder)
    episode = demos["episode"].numpy()
    ids, steps = np.unique(episode, return_counts=True)
    kept = {k: meta[k] for k in RUN_FIELDS + ("episode_success", "episode_steps") if k in meta}
    path = Path(path)
    given = {"given_action": demos["given_action"].numpy()} if "given_action" in demos.keys() else {}
    with atomic_write(path) as tmp:
        np.savez_compressed(tmp, planned_action=demos["planned_action"].numpy(), **given,
                            episode=ids.astype(np.int64), steps=steps.astype(np.int64),
                            metadata=np.array(json.dumps(kept, sort_keys=True)))
    return path


def _per_episode(f, key: str) -> dict[int, np.ndarray]:
    bounds = np.cumsum(np.concatenate([[0], f["steps"]]))
    return {int(e): f[key][a:b] for e, a, b in zip(f["episode"], bounds[:-1], bounds[1:])}


def load_record(path: str | Path) -> tuple[dict[int, np.ndarray], dict]:
    """Episode id -> the actions its replay gives the env [steps, 6] (the planned ones, or a DAgger
    record's ``given_action``), and the recorded run's metadata."""
    with np.load(path, allow_pickle=False) as f:
        key = "given_action" if "given_action" in f.files else "planned_action"
        return _per_episode(f, key), json.loads(str(f["metadata"]))


def load_record_labels(path: str | Path) -> dict[int, np.ndarray] | None:
    """A DAgger record's labels: episode id -> the expert's actions [steps, 6]; None for another record."""
    with np.load(path, allow_pickle=False) as f:
        return _per_episode(f, "planned_action") if "given_action" in f.files else None


def record_metadata(meta: dict) -> dict:
    """Fresh folder metadata for the run a record came from (no episodes yet)."""
    run = {k: meta[k] for k in RUN_FIELDS if k in meta}
    return new_metadata(run.pop("level"), run.pop("seed"), run.pop("episodes_requested"),
                        run.pop("expert"), **run)


class RecordedActions:
    """Stands in for the planner in :func:`rapac_rl.experts.run_episode`: serves one
    recorded episode's planned actions in order (delay 0, a plan every step, so a chunk of one)."""

    horizon = 1

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.t = actions, 0

    def reset(self) -> None:
        self.t = 0

    def plan(self, env_index: int = 0, shift: int = 0, committed: np.ndarray | None = None) -> np.ndarray:
        self.t += shift
        if self.t >= len(self.actions):
            raise RuntimeError(f"the replay outlasted its record of {len(self.actions)} steps: "
                               "the env no longer reproduces the recorded episode")
        return self.actions[self.t:]


__all__ = ["save_record", "load_record", "load_record_labels", "record_metadata", "RecordedActions"]
