"""The robot side's connection to a policy server: non-blocking requests, automatic reconnection."""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
import threading
import time
from concurrent.futures import Future

import numpy as np
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import WebSocketException

from rapac_rl.remote.protocol import ChunkResponse, ErrorResponse, Hello, InferRequest, ProtocolError, decode, encode


class ServerError(RuntimeError):
    """The server answered a request with an error."""


@dataclasses.dataclass
class Reply:
    """A chunk as the client received it."""

    action_chunk: np.ndarray
    compute_s: float
    """The server's own compute time."""
    round_trip_s: float
    """From :meth:`PolicyClient.submit` to the response's arrival, on the client's clock (the
    hand-off to the client's thread included: it is part of the delay a control loop sees)."""


class PolicyClient:
    """A websocket connection to a :class:`~rapac_rl.remote.PolicyServer`, run by a background thread.

    :meth:`submit` returns at once with a future, so a control loop never waits on the
    network. When the connection drops (the server restarts, the link fails) the requests in
    flight fail with :class:`ConnectionError`, requests made while disconnected fail at once,
    and the client reconnects every ``reconnect_delay_s`` until :meth:`close`.

    Args:
        url: ``ws://HOST:PORT``.

    Keyword Args:
        connect_timeout_s: how long :attr:`metadata` waits for the first connection.
        reconnect_delay_s: pause between connection attempts.

    Examples:
        See :class:`~rapac_rl.remote.PolicyServer`.
    """

    def __init__(self, url: str, *, connect_timeout_s: float = 10.0, reconnect_delay_s: float = 0.1):
        if not url.startswith(("ws://", "wss://")):
            raise ValueError(f"the server address must look like ws://HOST:PORT, got {url!r}")
        self.url, self.connect_timeout_s, self.reconnect_delay_s = url, connect_timeout_s, reconnect_delay_s
        self.connections = 0
        """How many times a connection was established (1 + the reconnections)."""
        self.last_error: BaseException | None = None
        self._metadata: dict | None = None
        self._connected = threading.Event()
        self._ids = itertools.count()
        self._pending: dict[int, tuple[Future, float]] = {}
        self._connection: ClientConnection | None = None
        self._closing = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True, name="rapac-policy-client")
        self._thread.start()
        self._task = asyncio.run_coroutine_threadsafe(self._keep_connected(), self._loop)

    # ------------------------------------------------------------------ public API
    @property
    def metadata(self) -> dict:
        """The server's hello metadata (waits for the first connection)."""
        if self._metadata is None and not self._connected.wait(self.connect_timeout_s):
            raise ConnectionError(f"could not connect to {self.url} within {self.connect_timeout_s} s"
                                  f" (last error: {self.last_error!r})")
        return self._metadata

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    @property
    def reconnects(self) -> int:
        return max(self.connections - 1, 0)

    def wait_connected(self, timeout_s: float) -> bool:
        """Waits up to ``timeout_s`` for a live connection; whether there is one."""
        return self._connected.wait(timeout_s)

    def submit(self, request: InferRequest) -> Future:
        """Sends ``request`` (its id is replaced by a fresh one); the future gives a :class:`Reply`."""
        future: Future = Future()
        request = dataclasses.replace(request, id=next(self._ids))
        asyncio.run_coroutine_threadsafe(self._send(request, future, time.perf_counter()), self._loop)
        return future

    def infer(self, request: InferRequest, timeout_s: float | None = 30.0) -> Reply:
        """Sends ``request`` and waits for its reply (and first, up to ``connect_timeout_s``, for a connection)."""
        self.wait_connected(self.connect_timeout_s)
        return self.submit(request).result(timeout_s)

    def close(self) -> None:
        self._closing = True
        asyncio.run_coroutine_threadsafe(self._close(), self._loop).result(10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def __enter__(self) -> PolicyClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ background thread
    async def _send(self, request: InferRequest, future: Future, submitted: float) -> None:
        connection = self._connection
        if connection is None:
            future.set_exception(ConnectionError(f"not connected to {self.url} (last error: {self.last_error!r})"))
            return
        self._pending[request.id] = (future, submitted)
        try:
            await connection.send(encode(request))
        except (OSError, WebSocketException) as err:
            self._fail(request.id, ConnectionError(f"sending to {self.url} failed: {err!r}"))

    def _fail(self, request_id: int, error: BaseException) -> None:
        future, _ = self._pending.pop(request_id, (None, 0.0))
        if future is not None and not future.done():
            future.set_exception(error)

    def _receive(self, data: bytes) -> None:
        received = time.perf_counter()
        message = decode(data)
        if isinstance(message, ErrorResponse) and message.id is None:
            self.last_error = ServerError(message.error)
            return
        if not isinstance(message, (ChunkResponse, ErrorResponse)):
            raise ProtocolError(f"unexpected {message.type!r} message from the server")
        future, sent = self._pending.pop(message.id, (None, 0.0))
        if future is None or future.done():
            return
        if isinstance(message, ErrorResponse):
            future.set_exception(ServerError(message.error))
        else:
            future.set_result(Reply(message.action_chunk, float(message.compute_s), received - sent))

    async def _keep_connected(self) -> None:
        while not self._closing:
            try:
                async with connect(self.url, compression=None, max_size=None, proxy=None,
                                   open_timeout=self.connect_timeout_s) as connection:
                    hello = decode(await connection.recv())
                    if not isinstance(hello, Hello):
                        raise ProtocolError(f"the server's first message is {hello.type!r}, not 'hello'")
                    self._metadata, self._connection = hello.metadata, connection
                    self.connections += 1
                    self._connected.set()
                    async for data in connection:
                        self._receive(data)
            except (OSError, TimeoutError, WebSocketException, ProtocolError) as err:
                self.last_error = err
            finally:
                self._connection = None
                self._connected.clear()
                for request_id in list(self._pending):
                    self._fail(request_id, ConnectionError(f"the connection to {self.url} was lost"))
            if not self._closing:
                await asyncio.sleep(self.reconnect_delay_s)

    async def _close(self) -> None:
        if self._connection is not None:
            await self._connection.close()
        self._task.cancel()
