"""A latency-injecting TCP proxy for the client path: netem's delay distributions where tc netem is not available.

Each direction's bytes are held for a delay drawn per read chunk from a :class:`Latency`
and forwarded in order (a chunk never overtakes the previous one, as TCP delivers), so a
round trip through the proxy gains two one-way delays, as with netem on loopback.

``python -m rapac_rl.cli.latency_proxy --target 127.0.0.1:8000 --port 8100 --delay-ms 20 --jitter-ms 10
--distribution pareto`` serves ``ws://127.0.0.1:8100`` in front of a policy server.
"""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np

from rapac_rl.remote.service import BackgroundService

DISTRIBUTIONS = ("uniform", "normal", "pareto")


class Latency:
    """One-way delays: ``delay_s`` plus ``jitter_s`` spread as ``distribution`` (never below 0).

    - ``"uniform"`` (netem's default): uniform in ``delay +- jitter``;
    - ``"normal"``: ``N(delay, jitter^2)``;
    - ``"pareto"`` (heavy-tailed): ``delay + jitter * Y`` with ``Y`` Lomax of shape 2 (mean 1,
      infinite variance): never below ``delay``, mean ``delay + jitter``, rare very late packets.

    Examples:
        >>> rng = np.random.default_rng(0)
        >>> Latency(0.02).sample(rng), round(Latency(0.02, 0.01, "uniform").sample(rng), 4)
        (0.02, 0.0227)
        >>> samples = [Latency(0.01, 0.01, "pareto").sample(rng) for _ in range(20000)]
        >>> min(samples) >= 0.01, 0.018 < float(np.mean(samples)) < 0.022
        (True, True)
    """

    def __init__(self, delay_s: float, jitter_s: float = 0.0, distribution: str = "uniform"):
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"delay_s must be a finite number >= 0, got {delay_s!r}")
        if not (math.isfinite(jitter_s) and jitter_s >= 0):
            raise ValueError(f"jitter_s must be a finite number >= 0, got {jitter_s!r}")
        if distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")
        self.delay_s, self.jitter_s, self.distribution = float(delay_s), float(jitter_s), distribution

    def sample(self, rng: np.random.Generator) -> float:
        if self.jitter_s == 0:
            return self.delay_s
        if self.distribution == "uniform":
            value = rng.uniform(self.delay_s - self.jitter_s, self.delay_s + self.jitter_s)
        elif self.distribution == "normal":
            value = rng.normal(self.delay_s, self.jitter_s)
        else:
            value = self.delay_s + self.jitter_s * rng.pareto(2.0)
        return max(float(value), 0.0)

    def describe(self) -> dict:
        return {"delay_s": self.delay_s, "jitter_s": self.jitter_s, "distribution": self.distribution}

    def __repr__(self) -> str:
        return f"Latency(delay_s={self.delay_s}, jitter_s={self.jitter_s}, distribution={self.distribution!r})"


class LatencyProxy(BackgroundService):
    """Forwards TCP connections from ``listen`` to ``target``, each direction delayed by ``latency``.

    Args:
        target_host, target_port: the server behind the proxy.
        latency: the one-way delay of each direction.

    Keyword Args:
        host, port: where the proxy listens (port 0: a free one; :attr:`port` tells which).
        seed: seeds the delays.

    Examples:
        >>> from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy
        >>> from rapac_rl.remote import PolicyClient, PolicyServer, actor_metadata
        >>> from rapac_rl.remote.protocol import InferRequest
        >>> actor = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)))
        >>> server = PolicyServer(actor, actor_metadata(actor), port=0).start()
        >>> proxy = LatencyProxy(server.host, server.port, Latency(0.05)).start()
        >>> request = InferRequest(0, np.zeros((1, 3), np.float32), np.zeros((1, 4, 2), np.float32),
        ...                        np.zeros((1, 4), bool), np.zeros((1, 1), np.int64))
        >>> with PolicyClient(proxy.url) as client:
        ...     client.infer(request).round_trip_s > 0.1
        True
        >>> proxy.stop(); server.stop()
    """

    name = "rapac-latency-proxy"

    def __init__(self, target_host: str, target_port: int, latency: Latency, *, host: str = "127.0.0.1",
                 port: int = 0, seed: int = 0):
        self.target_host, self.target_port, self.latency = target_host, target_port, latency
        super().__init__(host, port)
        self.rng = np.random.default_rng(seed)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        held: asyncio.Queue = asyncio.Queue()

        async def deliver() -> None:
            while (item := await held.get()) is not None:
                due, data = item
                await asyncio.sleep(max(due - time.monotonic(), 0.0))
                writer.write(data)
                await writer.drain()
            writer.close()

        delivery = asyncio.create_task(deliver())
        last_due = 0.0
        try:
            while data := await reader.read(1 << 16):
                last_due = max(last_due, time.monotonic() + self.latency.sample(self.rng))
                held.put_nowait((last_due, data))
        except ConnectionError:
            pass
        held.put_nowait(None)
        try:
            await delivery
        except ConnectionError:
            pass

    async def _handle(self, client_reader: asyncio.StreamReader, client_writer: asyncio.StreamWriter) -> None:
        try:
            server_reader, server_writer = await asyncio.open_connection(self.target_host, self.target_port)
        except OSError:
            client_writer.close()
            return
        await asyncio.gather(self._pipe(client_reader, server_writer), self._pipe(server_reader, client_writer))

    async def _listen(self) -> asyncio.Server:
        return await asyncio.start_server(self._handle, self.host, self.port)
