"""Researchers watching a running drive: a read-only fan-out of what the participant's socket is sent.

The runner's :class:`~.runner.Connection` hands every message it has sent to :meth:`WatchHubs.publish`,
which copies it into each watcher's queue and never awaits: a watcher with ``queue_size`` messages still
unsent (a slow link, a stalled tab) is dropped there and then, so no watcher
can add latency or backpressure to the participant's stream. Each watcher's own task drains its queue to
its socket (:mod:`backend.server.ws.watch`). A hub exists only while its episode runs in this process and
someone watches; it remembers the last ``hello`` and picture, so a watcher that joins mid-drive sees the
drive's frame format and the current picture at once.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from backend.server.ws.messages import FRAME_HEADER, FrameKind

Message = str | bytes
"""A text (JSON) or binary (frame) message exactly as the participant's socket was sent it."""


class WatchEnd:
    """Why a watcher's queue ended: the drive ended, the participant's connection ended, or it fell behind."""

    def __init__(self, reason: str) -> None:
        self.reason = reason


ENDED = "ended"
LEFT = "left"
DROPPED = "dropped"


@dataclass(eq=False)
class Watcher:
    """One researcher's read-only view of one episode: the queue its socket task drains."""

    limit: int
    queue: asyncio.Queue[Message | WatchEnd] = field(default_factory=asyncio.Queue)
    dropped: asyncio.Event = field(default_factory=asyncio.Event)
    """Set when it fell behind: its socket is closed at once, whatever it was sending."""
    reason: str | None = None
    """ENDED, LEFT or DROPPED once it has ended."""

    def offer(self, message: Message) -> bool:
        """Queue ``message``; False (and nothing queued) when ``limit`` messages wait already."""
        if self.queue.qsize() >= self.limit:
            return False
        self.queue.put_nowait(message)
        return True

    def end(self, reason: str) -> None:
        """No more messages: what is queued still goes out, then a :class:`WatchEnd` (DROPPED: nothing more)."""
        if self.reason is not None:
            return
        self.reason = reason
        if reason == DROPPED:
            while not self.queue.empty():
                self.queue.get_nowait()
            self.dropped.set()
        self.queue.put_nowait(WatchEnd(reason))


def _is_picture(message: bytes) -> bool:
    kind = message[1] if len(message) >= FRAME_HEADER.size else None
    return kind in (FrameKind.STILL, FrameKind.LIVE)


class WatchHubs:
    """The hubs of this process's running episodes, by episode row id (owned by the episode service)."""

    def __init__(self, queue_size: int = 64) -> None:
        self.queue_size = queue_size
        self._hubs: dict[int, set[Watcher]] = {}
        self._last: dict[int, tuple[str | None, bytes | None]] = {}

    def publish(self, episode_id: int, message: Message, is_hello: bool = False) -> None:
        """Copy ``message`` to every watcher of the episode; never blocks, drops whoever is full."""
        hello, picture = self._last.get(episode_id, (None, None))
        if isinstance(message, str):
            if is_hello:
                hello, picture = message, None
        elif _is_picture(message):
            picture = message
        self._last[episode_id] = (hello, picture)
        for watcher in list(self._hubs.get(episode_id, ())):
            if not watcher.offer(message):
                self.unwatch(episode_id, watcher)
                watcher.end(DROPPED)

    def runs(self, episode_id: int) -> bool:
        """Whether a participant's connection to the episode has sent anything here since it last ended."""
        return episode_id in self._last

    def watch(self, episode_id: int) -> Watcher:
        """A new watcher of the episode, its queue primed with the drive's hello and current picture."""
        watcher = Watcher(self.queue_size)
        for message in self._last.get(episode_id, (None, None)):
            if message is not None:
                watcher.offer(message)
        self._hubs.setdefault(episode_id, set()).add(watcher)
        return watcher

    def unwatch(self, episode_id: int, watcher: Watcher) -> None:
        hub = self._hubs.get(episode_id)
        if hub is not None:
            hub.discard(watcher)
            if not hub:
                del self._hubs[episode_id]

    def runner_left(self, episode_id: int, ended: bool) -> None:
        """The participant's connection to the episode ended here: end its watchers and forget it."""
        self._last.pop(episode_id, None)
        hub = self._hubs.pop(episode_id, None)
        for watcher in hub or ():
            watcher.end(ENDED if ended else LEFT)

    def watchers(self, episode_id: int) -> int:
        """How many watch the episode now."""
        return len(self._hubs.get(episode_id, ()))
