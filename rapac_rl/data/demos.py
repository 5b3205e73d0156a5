"""The on-disk format of expert demonstrations, and its loader.

A demonstration folder holds ``metadata.json`` and ``chunks/chunk_<k>/``, each chunk a
memory-mapped TensorDict (``TensorDict.memmap``) of the steps of a few whole episodes,
concatenated along one time axis ``[T]``:

================  ==============  ==========================================================
key               shape, dtype    meaning
================  ==============  ==========================================================
observation       [T, O] float32  the observation the expert acted on
action            [T, 6] float32  the executed action (env ``applied_action``: noise, clip)
planned_action    [T, 6] float32  the expert's action before noise and clipping
reward            [T, 1] float32  sparse reward of the step
done, success     [T, 1] bool     the episode ended at this step / ended in success
given_action      [T, 6] float32  DAgger episodes only: the learner's action the env was given
                                  (``planned_action`` is then the expert's label of the state)
episode, step     [T] int64       episode id and the step's index within its episode
================  ==============  ==========================================================

``metadata.json`` lists the finished chunks and per-episode outcomes; a chunk counts only
once it is listed there (the metadata is replaced atomically after the chunk is written).

Example:
    >>> import tempfile, numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> ep = {"observation": np.zeros((3, 4), np.float32), "action": np.zeros((3, 6), np.float32),
    ...       "planned_action": np.zeros((3, 6), np.float32), "reward": np.array([0., 0., 1.]),
    ...       "done": np.array([False, False, True]), "success": np.array([False, False, True])}
    >>> meta = new_metadata(level="cartpole_thrust", seed=0, episodes=1, expert={})
    >>> meta = add_chunk(folder, meta, {0: ep})
    >>> demos, meta = load_demos(folder)
    >>> demos["action"].shape, meta["success_rate"]
    (torch.Size([3, 6]), 1.0)
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from rapac_rl.atomic_files import write_json_atomic

METADATA = "metadata.json"
CHUNKS = "chunks"


def new_metadata(level: str, seed: int, episodes: int, expert: dict, **extra) -> dict:
    """Metadata of an empty demonstration run of ``episodes`` episodes."""
    return {"level": level, "env": f"kinetix/{level}", "seed": seed,
            "episodes_requested": episodes, "expert": expert, **extra,
            "chunks": [], "episode_success": {}, "episode_steps": {},
            "episodes": 0, "steps": 0, "success_rate": None}


def read_metadata(folder: str | Path) -> dict | None:
    """The folder's metadata, or None if it has none yet."""
    path = Path(folder) / METADATA
    return json.loads(path.read_text()) if path.exists() else None


def write_metadata(folder: str | Path, metadata: dict) -> None:
    """Replaces the folder's metadata atomically."""
    write_json_atomic(Path(folder) / METADATA, metadata)


def finished_episodes(metadata: dict) -> set[int]:
    """Ids of the episodes stored in the folder's listed chunks."""
    return {int(e) for e in metadata["episode_success"]}


def _chunk_tensordict(episodes: dict[int, dict[str, np.ndarray]]) -> TensorDict:
    parts = []
    for episode, rec in sorted(episodes.items()):
        n = len(rec["reward"])
        parts.append(TensorDict({
            "observation": torch.as_tensor(rec["observation"], dtype=torch.float32),
            "action": torch.as_tensor(rec["action"], dtype=torch.float32),
            "planned_action": torch.as_tensor(rec["planned_action"], dtype=torch.float32),
            **({"given_action": torch.as_tensor(rec["given_action"], dtype=torch.float32)}
               if "given_action" in rec else {}),
            "reward": torch.as_tensor(rec["reward"], dtype=torch.float32).reshape(n, 1),
            "done": torch.as_tensor(rec["done"], dtype=torch.bool).reshape(n, 1),
            "success": torch.as_tensor(rec["success"], dtype=torch.bool).reshape(n, 1),
            "episode": torch.full((n,), episode, dtype=torch.int64),
            "step": torch.arange(n, dtype=torch.int64),
        }, batch_size=[n]))
    return torch.cat(parts)


def add_chunk(folder: str | Path, metadata: dict,
              episodes: dict[int, dict[str, np.ndarray]]) -> dict:
    """Writes recorded episodes (id -> per-step arrays) as one chunk and lists it.

    Returns the updated metadata (also written to the folder).
    """
    folder = Path(folder)
    name = f"chunk_{min(episodes):06d}"
    path = folder / CHUNKS / name
    if path.exists():  # left over from an interrupted write: never listed
        shutil.rmtree(path)
    _chunk_tensordict(episodes).memmap(path)
    metadata = dict(metadata)
    metadata["chunks"] = metadata["chunks"] + [{"dir": name, "episodes": sorted(episodes)}]
    success = dict(metadata["episode_success"])
    steps = dict(metadata["episode_steps"])
    for episode, rec in episodes.items():
        success[str(episode)] = bool(rec["success"][-1])
        steps[str(episode)] = int(len(rec["reward"]))
    metadata.update(episode_success=success, episode_steps=steps, episodes=len(success),
                    steps=sum(steps.values()),
                    success_rate=sum(success.values()) / len(success))
    write_metadata(folder, metadata)
    return metadata


def load_demos(folder: str | Path) -> tuple[TensorDict, dict]:
    """All finished episodes of a demonstration folder, ordered by episode id.

    Returns a TensorDict ``[T]`` with the keys of the module's table (chunks loaded from
    their memory maps and concatenated in memory) and the metadata.
    """
    folder = Path(folder)
    metadata = read_metadata(folder)
    if metadata is None or not metadata["chunks"]:
        raise FileNotFoundError(f"no finished demonstrations in {folder}")
    chunks = sorted(metadata["chunks"], key=lambda c: min(c["episodes"]))
    parts = [TensorDict.load_memmap(folder / CHUNKS / c["dir"]) for c in chunks]
    return torch.cat([p.to_tensordict() for p in parts]), metadata


__all__ = ["load_demos", "read_metadata", "write_metadata", "new_metadata", "add_chunk",
           "finished_episodes"]
