"""Checkpoints: plain tensors and JSON-able specs in one ``torch.save`` file, read with ``weights_only``.

Every checkpoint is a dict with ``format``, ``kind`` (``"base"``, or the adapter a method
trains: ``"rapac"``, ``"a2c2"``), ``task``, ``spec`` (constructor arguments), ``state``
(tensors) and optionally ``train`` (the run's resolved configuration under ``args``; step,
optimizer state, RNG state: what resuming needs). Base checkpoints also carry ``hash``, a
SHA-256 of their spec and weights; their spec's ``family`` names the base (``"dit"`` for a
:class:`~rapac_rl.policies.DiffusionPolicy`; absent means a flow policy). Adapter checkpoints
(every other kind) hold only their own weights and record their base under ``base``:
``path``, ``relpath`` (from the adapter's folder) and ``hash``; loading them onto any other
base fails. Writes are atomic (a temporary file, then ``os.replace``).

How a checkpoint of each kind becomes an actor is the method registry's
(:func:`rapac_rl.methods.load_actor`); this module rebuilds only the frozen base policy.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch

from rapac_rl.atomic_files import atomic_write
from rapac_rl.policies.diffusion_policy import DiffusionPolicy
from rapac_rl.policies.flow_policy import FlowPolicy
from rapac_rl.policies.generator_actor import ChunkGenerator

FORMAT = "rapac_rl.checkpoint/1"

#: Base families: the policy class a base spec rebuilds.
FAMILIES: dict[str, type] = {"flow": FlowPolicy, "dit": DiffusionPolicy}


class CheckpointError(ValueError):
    """A checkpoint does not fit what it is loaded for (another task, another base, another kind)."""


def content_hash(spec: dict, state: dict[str, torch.Tensor]) -> str:
    """SHA-256 of a spec and its weights (names, dtypes, shapes and bytes)."""
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode())
    for name in sorted(state):
        tensor = state[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)}".encode())
        digest.update(tensor.view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def save_checkpoint(
    path: str | Path,
    *,
    kind: str,
    task: str,
    spec: dict,
    state: dict[str, torch.Tensor],
    base: str | Path | None = None,
    train: dict | None = None,
) -> Path:
    """Writes a checkpoint atomically; returns its path.

    Args:
        path: the file.
        kind: ``"base"``, or an adapter's kind (``"rapac"``, ``"a2c2"``).
        task: the env name it was trained for, e.g. ``"kinetix/cartpole_thrust"``.
        spec: JSON-able constructor arguments.
        state: the weights to store (for adapters, only the adapter's).
        base: for adapters, the base checkpoint they were trained on.
        train: resumable training state (plain tensors, numbers, lists, dicts).

    Examples:
        >>> import tempfile, torch
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2))
        >>> path = save_checkpoint(tempfile.mkdtemp() + "/base.pt", kind="base", task="kinetix/catapult",
        ...                        spec=policy.spec(), state=policy.state_dict())
        >>> type(load_policy(path)).__name__
        'FlowPolicy'
    """
    if not kind or not isinstance(kind, str):
        raise ValueError(f"kind must be 'base' or an adapter's kind, got kind={kind!r}")
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in state.items()}
    data = {"format": FORMAT, "kind": kind, "task": task, "spec": spec, "state": state}
    if kind == "base":
        data["hash"] = content_hash(spec, state)
    else:
        if base is None:
            raise ValueError(f"a {kind!r} checkpoint must name the base checkpoint it was trained on")
        base = Path(base).resolve()
        data["base"] = {"path": str(base), "relpath": os.path.relpath(base, path.resolve().parent),
                        "hash": read_checkpoint(base, kind="base")["hash"]}
    if train is not None:
        data["train"] = train
    return write_checkpoint_data(data, path)


def write_checkpoint_data(data: dict, path: str | Path) -> Path:
    """Writes checkpoint ``data`` (as :func:`read_checkpoint` returns it) to ``path`` atomically."""
    path = Path(path)
    with atomic_write(path) as tmp:
        torch.save(data, tmp)
    return path


def read_checkpoint(path: str | Path, *, kind: str | None = None, task: str | None = None) -> dict:
    """Loads a checkpoint (``weights_only``) and checks its format, and its kind and task when given."""
    path = Path(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as error:  # torch's message for some of these advises unsafe loading: never pass it on
        raise CheckpointError(f"{path} is not a valid checkpoint ({_unreadable(path, error)})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a rapac_rl checkpoint (expected format {FORMAT!r})")
    if kind is not None and data["kind"] != kind:
        raise CheckpointError(f"{path} is a {data['kind']!r} checkpoint, expected a {kind!r} one")
    if task is not None and data["task"] != task:
        raise CheckpointError(f"{path} was trained for task {data['task']!r}, not for task {task!r}")
    if data["kind"] == "base" and content_hash(data["spec"], data["state"]) != data["hash"]:
        raise CheckpointError(f"{path}: its weights do not match its recorded hash {data['hash']}")
    return data


def _unreadable(path: Path, error: Exception) -> str:
    """Why ``torch.load`` could not read ``path``, in words that suggest no unsafe retry."""
    if path.is_dir():
        return "it is a folder"
    if path.stat().st_size == 0:
        return "the file is empty"
    with open(path, "rb") as f:
        if f.read(4) == b"PK\x03\x04":  # torch.save's zip container, unreadable past its start
            return "the file is truncated or damaged"
    return "the file is not a torch.save file of plain tensors"


def file_hash(path: str | Path) -> str:
    """SHA-256 of a file's bytes: what a results cell records of every checkpoint it loaded."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def loaded_files(path: str | Path, *, task: str | None = None) -> list[Path]:
    """Checks that the checkpoint at ``path`` loads (and is for ``task``) without building its actor;
    returns every file loading it reads: the file, and for an adapter its base.

    Raises FileNotFoundError or :class:`CheckpointError` with a one-line message naming the file.
    """
    data = read_checkpoint(path, task=task)
    if data["kind"] == "base":
        return [Path(path)]
    base, _ = resolve_base(path, data)
    return [Path(path), base]


def family(spec: dict) -> str:
    """The base family a base spec names (``"flow"`` or ``"dit"``)."""
    name = spec.get("family", "flow")
    if name not in FAMILIES:
        raise CheckpointError(f"unknown base family {name!r}; known: {sorted(FAMILIES)}")
    return name


def base_policy(data: dict, sampler: tuple[str, int] | None = None) -> ChunkGenerator:
    """The frozen base policy of base checkpoint ``data`` (:func:`read_checkpoint`), in eval mode, no grad.

    ``sampler``: diffusion bases only, ``(name, steps)`` replaces the saved sampler.
    """
    policy = FAMILIES[family(data["spec"])].from_spec(data["spec"])
    policy.load_state_dict(data["state"])
    if sampler is not None:
        if not hasattr(policy, "use_sampler"):
            raise CheckpointError(f"sampler={sampler} applies to diffusion bases; this base is a "
                                  f"{family(data['spec'])!r} policy")
        policy.use_sampler(*sampler)
    return policy.eval().requires_grad_(False)


def load_policy(path: str | Path, *, task: str | None = None) -> ChunkGenerator:
    """The frozen base policy (:class:`FlowPolicy` or :class:`DiffusionPolicy`) of a base checkpoint.

    In eval mode, no grad.
    """
    return base_policy(read_checkpoint(path, kind="base", task=task))


def resolve_base(path: str | Path, data: dict, base: str | Path | None = None) -> tuple[Path, dict]:
    """The base checkpoint of an adapter checkpoint: ``base`` if given, else the recorded one.

    Raises :class:`CheckpointError` when that base is not the one the adapter was trained
    on (another hash) or is for another task.
    """
    ref = data["base"]
    if base is None:
        candidates = [Path(os.path.normpath(Path(path).parent / ref["relpath"])), Path(ref["path"])]
        found = [c for c in candidates if c.exists()]
        if not found:
            raise FileNotFoundError(
                f"{path} was trained on base {ref['path']}, which is missing (also looked for "
                f"{candidates[0]}); pass base=... to load it onto a copy of that base")
        base = found[0]
    base_data = read_checkpoint(base, kind="base")
    if base_data["hash"] != ref["hash"]:
        raise CheckpointError(
            f"{path} was trained on base {ref['path']} (sha256 {ref['hash'][:16]}...), but base "
            f"{base} has sha256 {base_data['hash'][:16]}...: another base")
    if base_data["task"] != data["task"]:
        raise CheckpointError(f"{path} is for task {data['task']!r} but base {base} is for {base_data['task']!r}")
    return Path(base), base_data
