"""A websocket policy server: any actor :func:`~rapac_rl.policies.load_actor` rebuilds, answering chunk requests.

One connection is one client; requests on it are answered in order. A request that
cannot be read or answered (bad msgpack, another protocol version, wrong shapes, too
large, an error in the actor) gets an :class:`~rapac_rl.remote.protocol.ErrorResponse`
and the server goes on serving.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from websockets.asyncio.server import ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from rapac_rl.policies.checkpoint import file_hash
from rapac_rl.remote.service import BackgroundService
from rapac_rl.remote.protocol import (
    MAX_REQUEST_BYTES,
    VERSION,
    ChunkResponse,
    ErrorResponse,
    Hello,
    InferRequest,
    ProtocolError,
    decode,
    encode,
)

FRAME_LIMIT_FACTOR = 4
"""websockets drops a connection whose frame exceeds ``FRAME_LIMIT_FACTOR * max_request_bytes``
without reading it; larger requests up to there are read and answered with an error."""

REQUEST_KEYS = {
    "pending_actions": ("pending", "actions"),
    "pending_mask": ("pending", "mask"),
    "delay": ("pending", "delay"),
    "queue_actions": ("queue", "actions"),
    "queue_mask": ("queue", "mask"),
}
"""Where each request field goes in the tensordict the actor reads (besides the observation)."""


def method_name(actor: TensorDictModuleBase) -> str:
    """The name ``python -m rapac_rl.eval`` gives the method this actor implements."""
    from rapac_rl.baselines.a2c2 import A2C2Actor
    from rapac_rl.baselines.rtc import RTCActor
    from rapac_rl.policies.rapac import RAPACActor

    if isinstance(actor, RTCActor):
        return "rtc" if actor.config.mask == "soft" else "rtc-hard"
    if isinstance(actor, RAPACActor):
        if actor.config.variant != "full":
            return f"rapac-{actor.config.variant}"
        return "rapac-bypass" if actor.bypass_when_empty else "rapac"
    return "a2c2" if isinstance(actor, A2C2Actor) else "naive"


def actor_metadata(actor: TensorDictModuleBase, **extra) -> dict:
    """What a client needs to know about a loaded actor (sent in the server's hello)."""
    policy = actor.policy
    obs_shape = [policy.config.obs_dim] if policy.obs_horizon == 1 else [policy.obs_horizon, policy.config.obs_dim]
    config = getattr(actor, "config", None)
    meta = {
        "protocol": VERSION,
        "method": method_name(actor),
        "alignment": actor.alignment,
        "horizon": policy.config.horizon,
        "action_dim": policy.config.action_dim,
        "observation_key": actor.observation_key,
        "observation_shape": obs_shape,
        "max_delay": getattr(config, "max_delay", None),
        "reads_queue": any(isinstance(k, tuple) and k[0] == "queue" for k in actor.in_keys),
        "noise_scale": actor.noise_scale,
    }
    checkpoint = getattr(actor, "checkpoint", None)
    if checkpoint is not None:
        meta["checkpoint"] = str(checkpoint)
        meta["checkpoint_sha256"] = file_hash(checkpoint)
    return {**meta, **extra}


class PolicyServer(BackgroundService):
    """Serves ``actor`` over websockets; :meth:`serve_forever` in the foreground, :meth:`start` in a thread.

    Args:
        actor: a chunk actor (reads its observation key and the pending/queue entries it
            needs, writes ``"action_chunk"``), as :func:`~rapac_rl.policies.load_actor` returns.
        metadata: sent to every client on connect (see :func:`actor_metadata`).

    Keyword Args:
        host, port: where to listen (port 0: any free port; :attr:`port` tells which).
        max_request_bytes: larger requests get an error reply.

    Examples:
        >>> from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy
        >>> from rapac_rl.remote import PolicyClient
        >>> actor = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)))
        >>> server = PolicyServer(actor, actor_metadata(actor), port=0).start()
        >>> with PolicyClient(server.url) as client:
        ...     client.metadata["method"], client.metadata["horizon"]
        ('naive', 8)
        >>> server.stop()
    """

    name = "rapac-policy-server"
    start_timeout_s = 30.0

    def __init__(self, actor: TensorDictModuleBase, metadata: dict, *, host: str = "127.0.0.1", port: int = 8000,
                 max_request_bytes: int = MAX_REQUEST_BYTES):
        super().__init__(host, port)
        self.actor = actor
        self.metadata = {**metadata, "max_request_bytes": max_request_bytes}
        self.max_request_bytes = max_request_bytes

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # ------------------------------------------------------------------ answering
    def answer(self, message: bytes | str) -> ChunkResponse | ErrorResponse:
        """The reply to one received frame (never raises)."""
        if len(message) > self.max_request_bytes:
            return ErrorResponse(None, f"request of {len(message)} bytes is over the limit of "
                                       f"{self.max_request_bytes} bytes")
        try:
            request = decode(message)
        except ProtocolError as err:
            return ErrorResponse(None, str(err))
        if not isinstance(request, InferRequest):
            return ErrorResponse(getattr(request, "id", None), f"the server answers 'infer' messages, got {request.type!r}")
        try:
            start = time.perf_counter()
            chunk = self._compute(request)
            return ChunkResponse(request.id, chunk, time.perf_counter() - start)
        except Exception as err:  # the actor's own errors go back to the client; the server serves on
            return ErrorResponse(request.id, f"{type(err).__name__}: {err}")

    def _compute(self, request: InferRequest) -> np.ndarray:
        expected = tuple(self.metadata["observation_shape"])
        if request.observation.shape[1:] != expected:
            raise ProtocolError(f"observation has shape {request.observation.shape}, expected (batch, *{expected})")
        if not np.isfinite(request.observation).all():
            raise ProtocolError("observation has non-finite values")
        entries = {self.metadata["observation_key"]: request.observation}
        entries.update({key: getattr(request, name) for name, key in REQUEST_KEYS.items()
                        if getattr(request, name) is not None})
        td = TensorDict({k: torch.from_numpy(np.asarray(v)) for k, v in entries.items()},
                        batch_size=request.observation.shape[:1])
        missing = [k for k in self.actor.in_keys if k not in td.keys(True)]
        if missing:
            raise ProtocolError(f"the served actor reads {missing}, which the request lacks")
        with torch.no_grad():
            return self.actor(td).get("action_chunk").numpy()

    # ------------------------------------------------------------------ serving
    async def _handle(self, connection: ServerConnection) -> None:
        try:
            await connection.send(encode(Hello(self.metadata)))
            async for message in connection:
                reply = self.answer(message)
                if isinstance(reply, ErrorResponse):
                    print(f"rapac_rl.serve: error reply to {connection.remote_address}: {reply.error}", file=sys.stderr)
                await connection.send(encode(reply))
        except ConnectionClosed:
            pass  # the client went away, possibly with a request in flight

    async def _listen(self):
        # OpenMP's thread count is per calling thread: without this a server thread computes with
        # every core and, through other reduction orders, 1 ulp away from the same actor in process
        torch.set_num_threads(torch.get_num_threads())
        return serve(self._handle, self.host, self.port, compression=None,
                     max_size=FRAME_LIMIT_FACTOR * self.max_request_bytes)
