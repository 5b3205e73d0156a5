"""An asyncio server that runs in this thread until interrupted, or in a background thread started and stopped."""

from __future__ import annotations

import asyncio
import threading
from typing import Any


class BackgroundService:
    """Base of :class:`~rapac_rl.remote.PolicyServer` and :class:`~rapac_rl.remote.proxy.LatencyProxy`.

    Subclasses implement :meth:`_listen`, which returns the listening server as an async
    context manager (``asyncio.start_server``'s or websockets' ``serve``); ``port=0``
    picks a free port, which :attr:`port` holds once the service listens.

    Examples:
        >>> class Echo(BackgroundService):
        ...     async def _listen(self):
        ...         return await asyncio.start_server(lambda r, w: w.close(), self.host, self.port)
        >>> service = Echo("127.0.0.1", 0).start()
        >>> service.port > 0
        True
        >>> service.stop()
    """

    name = "rapac-service"
    """The background thread's name, and what a failed start says did not listen."""
    start_timeout_s = 10.0

    def __init__(self, host: str, port: int):
        self.host, self.port = host, port
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopped: asyncio.Event | None = None
        self._thread: threading.Thread | None = None

    async def _listen(self) -> Any:
        raise NotImplementedError

    async def _serve(self, ready: threading.Event | None = None) -> None:
        self._loop, self._stopped = asyncio.get_running_loop(), asyncio.Event()
        async with await self._listen() as server:
            self.port = server.sockets[0].getsockname()[1]
            if ready is not None:
                ready.set()
            await self._stopped.wait()

    def serve_forever(self, banner: str | None = None) -> None:
        """Serves in this thread until Ctrl-C, printing ``banner`` (if given) first."""
        if banner is not None:
            print(banner, flush=True)
        try:
            asyncio.run(self._serve())
        except KeyboardInterrupt:
            pass

    def start(self):
        """Serves in a background thread; returns self once it listens."""
        ready = threading.Event()
        self._thread = threading.Thread(target=asyncio.run, args=(self._serve(ready),), daemon=True, name=self.name)
        self._thread.start()
        if not ready.wait(self.start_timeout_s):
            raise RuntimeError(f"{self.name} did not start listening on {self.host}:{self.port}")
        return self

    def stop(self) -> None:
        """Stops a service started with :meth:`start` and closes its connections."""
        if self._loop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._stopped.set)
            self._thread.join(10)
            self._thread = None
