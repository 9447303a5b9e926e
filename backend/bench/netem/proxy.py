"""A loopback TCP proxy that relays every connection to an upstream server through a network profile.

It works below HTTP, so page loads, API calls and the episode WebSocket all cross the same shaped link. Each
direction of each connection is cut into packets of at most ``PACKET_BYTES``; every packet gets a delivery
time from the profile (backend/bench/netem/profiles.py: bandwidth, delay with jitter, in-order delivery,
stalls) and is written to the other side when that time comes. The proxy runs its own event loop on a thread,
so synchronous code (Playwright's sync API, the bench) can use it as a context manager.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import threading
from dataclasses import dataclass

import numpy as np

from backend.bench.netem.profiles import NetworkProfile

#: the most bytes one packet carries (an Ethernet TCP segment)
PACKET_BYTES = 1460
READ_BYTES = 65536


@dataclass
class LinkStats:
    """What one direction of all connections carried."""

    bytes: int = 0
    packets: int = 0
    stalls: int = 0


class LinkSchedule:
    """One direction of one connection: assigns each packet its delivery time (loop clock, seconds)."""

    def __init__(self, profile: NetworkProfile, rng: np.random.Generator, stats: LinkStats) -> None:
        self.profile = profile
        self.rng = rng
        self.stats = stats
        self.wire_free = 0.0  # when the bottleneck has sent everything queued so far
        self.last_delivery = 0.0
        self.stall_until = 0.0

    def schedule(self, now: float, size: int) -> float:
        """When a packet of ``size`` bytes read at ``now`` reaches the other side."""
        profile = self.profile
        sent = now
        if profile.bandwidth_bps is not None:
            self.wire_free = max(self.wire_free, now) + 8 * size / profile.bandwidth_bps
            sent = self.wire_free
        delay = profile.rtt_ms / 2000
        if profile.jitter_ms:
            delay = self.rng.normal(delay, profile.jitter_ms / 2000 / math.sqrt(2))
        deliver = max(sent + max(delay, 0.0), self.last_delivery, self.stall_until)
        if profile.stall_p and self.rng.random() < profile.stall_p:
            # this packet is lost and comes again after the pause; everything behind it waits (in order)
            self.stall_until = deliver + self.rng.uniform(*profile.stall_ms) / 1000
            deliver = self.stall_until
            self.stats.stalls += 1
        self.last_delivery = deliver
        self.stats.bytes += size
        self.stats.packets += 1
        return deliver

    def backlog_s(self, now: float) -> float:
        """How long the bottleneck is still busy with what it holds [s] (0 without a bandwidth cap)."""
        return max(0.0, self.wire_free - now)


class ShapingProxy:
    """Listens on ``127.0.0.1:port`` (a free port by default) and relays to ``upstream`` through ``profile``.

    ``rng`` seeds the jitter and the stalls; each direction of each connection draws from its own child
    stream (``rng.spawn``). Use as a context manager, or ``start()`` / ``stop()``.
    """

    def __init__(
        self,
        upstream: tuple[str, int],
        profile: NetworkProfile,
        rng: np.random.Generator,
        host: str = "127.0.0.1",
        port: int = 0,
    ) -> None:
        self.upstream = upstream
        self.profile = profile
        self.rng = rng
        self.host = host
        self.port = port
        self.to_client = LinkStats()
        self.to_server = LinkStats()
        self.connections = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task] = set()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def __enter__(self) -> ShapingProxy:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Binds the port and starts relaying (returns once it listens)."""
        if self._loop is not None:
            raise RuntimeError("the proxy is already running")
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name=f"proxy-{self.profile.name}", daemon=True)
        self._thread.start()
        listening = asyncio.run_coroutine_threadsafe(self._listen(), loop)
        listening.result(timeout=10)

    def stop(self) -> None:
        """Closes the listener and every relayed connection, and ends the thread."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        asyncio.run_coroutine_threadsafe(self._close(), loop).result(timeout=10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=10)
        loop.close()
        self._loop = self._thread = None

    async def _listen(self) -> None:
        self._server = await asyncio.start_server(self._accept, self.host, self.port, family=socket.AF_INET)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _close(self) -> None:
        if self._server is not None:
            self._server.close()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _accept(self, client_reader: asyncio.StreamReader, client_writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        self.connections += 1
        try:
            try:
                server_reader, server_writer = await asyncio.open_connection(*self.upstream)
            except OSError:
                client_writer.close()
                return
            up_rng, down_rng = self.rng.spawn(2)
            up = LinkSchedule(self.profile, up_rng, self.to_server)
            down = LinkSchedule(self.profile, down_rng, self.to_client)
            pumps = [
                asyncio.create_task(self._pump(client_reader, server_writer, up)),
                asyncio.create_task(self._pump(server_reader, client_writer, down)),
            ]
            try:
                # a side that fails (reset, closed) ends the whole connection; a clean end of input waits for
                # the other direction to finish too
                done, pending = await asyncio.wait(pumps, return_when=asyncio.FIRST_EXCEPTION)
                if pending and any(task.exception() is not None for task in done):
                    for task in pending:
                        task.cancel()
                await asyncio.gather(*pumps, return_exceptions=True)
            finally:
                for task in pumps:
                    task.cancel()
                server_writer.close()
        except asyncio.CancelledError:
            pass  # the proxy stops: the connection just ends (asyncio logs a handler task that ends cancelled)
        finally:
            client_writer.close()
            if task is not None:
                self._tasks.discard(task)

    async def _pump(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, link: LinkSchedule) -> None:
        """Reads one side, delivers to the other at each packet's time; the end of input is passed on last."""
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[tuple[float, bytes | None]] = asyncio.Queue()
        delivery = asyncio.create_task(self._deliver(queue, writer))
        try:
            while True:
                try:
                    data = await reader.read(READ_BYTES)
                except (ConnectionError, OSError):
                    data = b""
                now = loop.time()
                if not data:
                    queue.put_nowait((max(link.last_delivery, now), None))
                    break
                for start in range(0, len(data), PACKET_BYTES):
                    packet = data[start : start + PACKET_BYTES]
                    queue.put_nowait((link.schedule(now, len(packet)), packet))
                # behind a bottleneck the sender waits once its queue is full
                excess = link.backlog_s(loop.time()) - self.profile.queue_s
                if excess > 0:
                    await asyncio.sleep(excess)
            await delivery
        finally:
            delivery.cancel()
            with contextlib.suppress(asyncio.CancelledError, ConnectionError, OSError):
                await delivery

    @staticmethod
    async def _deliver(queue: asyncio.Queue[tuple[float, bytes | None]], writer: asyncio.StreamWriter) -> None:
        loop = asyncio.get_running_loop()
        while True:
            at, data = await queue.get()
            wait = at - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            if data is None:
                with contextlib.suppress(OSError, RuntimeError):
                    if writer.can_write_eof():
                        writer.write_eof()
                return
            writer.write(data)
            await writer.drain()
