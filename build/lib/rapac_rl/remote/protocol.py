"""The policy server's wire format: versioned msgpack messages over websockets.

Every message is a msgpack map with ``"v"`` (:data:`VERSION`) and ``"type"``:

- ``"hello"`` (server -> client, once per connection): ``"metadata"``, what the served
  actor needs and gives (task, method, alignment, horizon, action dim, pending slots,
  observation key and shape, checkpoint and its SHA-256, the largest request accepted).
- ``"infer"`` (client -> server): ``"id"`` (an int the response repeats), the batch
  ``"observation"`` ``[B, *O]``, ``"pending_actions"`` ``[B, d_max, A]`` (what the client
  will execute while it waits), ``"pending_mask"`` ``[B, d_max]``, ``"delay"`` ``[B, 1]``
  (the delay, in control steps, the client expects), and where the actor reads them
  (RTC) ``"queue_actions"`` ``[B, H, A]`` and ``"queue_mask"`` ``[B, H]``.
- ``"chunk"`` (server -> client): ``"id"``, ``"action_chunk"`` ``[B, H, A]`` and
  ``"compute_s"``, the server's own compute time in seconds.
- ``"error"`` (server -> client): ``"id"`` (None when the request could not be read) and
  a one-line ``"error"``.

Arrays travel as maps ``{"__nd__": True, "dtype", "shape", "data"}`` of raw
little-endian bytes (as openpi's ``msgpack_numpy``), restricted to :data:`DTYPES`.

Examples:
    >>> import numpy as np
    >>> request = InferRequest(id=3, observation=np.zeros((1, 4), np.float32),
    ...                        pending_actions=np.zeros((1, 2, 6), np.float32),
    ...                        pending_mask=np.array([[True, False]]), delay=np.array([[1]]))
    >>> decoded = decode(encode(request))
    >>> type(decoded).__name__, decoded.id, decoded.pending_mask.tolist()
    ('InferRequest', 3, [[True, False]])
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields

import msgpack
import numpy as np

VERSION = 1
"""Bumped whenever a message changes meaning; both sides refuse other versions."""

MAX_REQUEST_BYTES = 8 * 2**20
"""The largest request the server accepts by default (a batch of Kinetix observations is ~1 kB a row)."""

DTYPES = ("float32", "float64", "bool", "int64")


class ProtocolError(ValueError):
    """A message that cannot be read: not msgpack, another version, a missing or malformed field."""


def _pack_array(value: np.ndarray) -> dict:
    array = np.ascontiguousarray(value)
    if array.dtype.name not in DTYPES:
        raise ProtocolError(f"arrays must have one of the dtypes {DTYPES}, got {array.dtype.name}")
    return {"__nd__": True, "dtype": array.dtype.name, "shape": list(array.shape),
            "data": array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()}


def _unpack_array(obj: dict):
    if not obj.get("__nd__"):
        return obj
    dtype, shape = obj.get("dtype"), obj.get("shape")
    if dtype not in DTYPES or not isinstance(shape, list) or not all(isinstance(n, int) and n >= 0 for n in shape):
        raise ProtocolError(f"bad array header: dtype={dtype!r}, shape={shape!r}")
    data = obj.get("data")
    expected = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if not isinstance(data, bytes) or len(data) != expected:
        raise ProtocolError(f"array of dtype {dtype} and shape {shape} needs {expected} bytes, "
                            f"got {len(data) if isinstance(data, bytes) else type(data).__name__}")
    return np.frombuffer(data, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype).reshape(shape)


@dataclass
class Hello:
    metadata: dict
    type = "hello"


@dataclass
class InferRequest:
    id: int
    observation: np.ndarray
    pending_actions: np.ndarray
    pending_mask: np.ndarray
    delay: np.ndarray
    queue_actions: np.ndarray | None = None
    queue_mask: np.ndarray | None = None
    type = "infer"

    def __post_init__(self):
        for name in ("observation", "pending_actions", "pending_mask", "delay"):
            if not isinstance(getattr(self, name), np.ndarray):
                raise ProtocolError(f"infer field {name!r} must be an array, got {type(getattr(self, name)).__name__}")
        batch = self.observation.shape[:1]
        expected = {"pending_actions": 3, "pending_mask": 2, "delay": 2, "queue_actions": 3, "queue_mask": 2}
        for name, ndim in expected.items():
            value = getattr(self, name)
            if value is not None and (value.ndim != ndim or value.shape[:1] != batch):
                raise ProtocolError(f"infer field {name!r} has shape {value.shape}, expected {ndim} dims "
                                    f"with batch {tuple(batch)} like the observation")
        if self.observation.ndim < 2:
            raise ProtocolError(f"observation must be [batch, ...], got shape {self.observation.shape}")


@dataclass
class ChunkResponse:
    id: int
    action_chunk: np.ndarray
    compute_s: float
    type = "chunk"


@dataclass
class ErrorResponse:
    id: int | None
    error: str
    type = "error"


MESSAGES = {cls.type: cls for cls in (Hello, InferRequest, ChunkResponse, ErrorResponse)}


def encode(message: Hello | InferRequest | ChunkResponse | ErrorResponse) -> bytes:
    """The msgpack bytes of ``message`` (optional fields that are None are left out)."""
    body = {"v": VERSION, "type": message.type}
    for f in fields(message):
        value = getattr(message, f.name)
        if value is not None or f.default is MISSING:
            body[f.name] = _pack_array(value) if isinstance(value, np.ndarray) else value
    return msgpack.packb(body, use_bin_type=True)


def decode(data: bytes) -> Hello | InferRequest | ChunkResponse | ErrorResponse:
    """The message in ``data``; :class:`ProtocolError` naming what is wrong otherwise."""
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError(f"messages are binary msgpack frames, got a {type(data).__name__} frame")
    try:
        body = msgpack.unpackb(data, raw=False, object_hook=_unpack_array, strict_map_key=True)
    except ProtocolError:
        raise
    except Exception as err:
        raise ProtocolError(f"not a msgpack message ({type(err).__name__}: {err})") from None
    if not isinstance(body, dict):
        raise ProtocolError(f"a message is a msgpack map, got {type(body).__name__}")
    if body.get("v") != VERSION:
        raise ProtocolError(f"protocol version {body.get('v')!r} is not supported (this side speaks {VERSION})")
    cls = MESSAGES.get(body.get("type"))
    if cls is None:
        raise ProtocolError(f"unknown message type {body.get('type')!r}; known: {sorted(MESSAGES)}")
    names = [f.name for f in fields(cls)]
    missing = [f.name for f in fields(cls) if f.default is MISSING and f.name not in body]
    if missing:
        raise ProtocolError(f"{cls.type!r} message lacks {missing}")
    unknown = sorted(set(body) - set(names) - {"v", "type"})
    if unknown:
        raise ProtocolError(f"{cls.type!r} message has unknown fields {unknown}")
    for name, kinds in _SCALARS.items():
        if name in body and not isinstance(body[name], kinds) or isinstance(body.get(name), bool):
            raise ProtocolError(f"{cls.type!r} field {name!r} has type {type(body[name]).__name__}")
    try:
        return cls(**{n: body[n] for n in names if n in body})
    except (TypeError, ValueError) as err:
        raise ProtocolError(str(err)) from None


_SCALARS = {"id": (int, type(None)), "compute_s": (float, int), "metadata": dict, "error": str}
