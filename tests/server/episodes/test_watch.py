"""The watchers' fan-out on its own: copies, late joiners, and a watcher that falls behind is dropped."""

from __future__ import annotations

import asyncio

from backend.server.episodes.watch import DROPPED, ENDED, LEFT, WatchEnd, WatchHubs
from backend.server.ws.messages import FrameHeader, FrameKind


def _frame(kind: FrameKind, index: int) -> bytes:
    return FrameHeader(kind, index, 0).pack(b"png")


def _drain(queue: asyncio.Queue) -> list:
    items = []
    while not queue.empty():
        items.append(queue.get_nowait())
    return items


def test_a_late_watcher_gets_the_hello_and_the_current_picture_then_every_message():
    async def run() -> None:
        hubs = WatchHubs(queue_size=8)
        hubs.publish(1, '{"type":"hello"}', is_hello=True)
        hubs.publish(1, _frame(FrameKind.STILL, 0))
        hubs.publish(1, _frame(FrameKind.LIVE, 0))
        assert hubs.runs(1) and not hubs.runs(2)
        watcher = hubs.watch(1)
        hubs.publish(1, '{"type":"action"}')
        hubs.publish(2, _frame(FrameKind.LIVE, 5))  # another episode: not this watcher's
        assert _drain(watcher.queue) == ['{"type":"hello"}', _frame(FrameKind.LIVE, 0), '{"type":"action"}']
        hubs.publish(1, '{"type":"episode_end"}')
        hubs.runner_left(1, ended=True)
        *last, end = _drain(watcher.queue)
        assert last == ['{"type":"episode_end"}'] and isinstance(end, WatchEnd) and watcher.reason == ENDED
        assert not hubs.runs(1) and hubs.watchers(1) == 0

    asyncio.run(run())


def test_a_watcher_that_falls_behind_is_dropped_and_the_others_keep_everything():
    async def run() -> None:
        hubs = WatchHubs(queue_size=4)
        hubs.publish(1, '{"type":"hello"}', is_hello=True)
        slow, quick = hubs.watch(1), hubs.watch(1)
        seen = _drain(quick.queue)
        for index in range(10):
            hubs.publish(1, _frame(FrameKind.LIVE, index))  # never waits, whoever is behind
            seen += _drain(quick.queue)
        assert seen == ['{"type":"hello"}'] + [_frame(FrameKind.LIVE, index) for index in range(10)]
        assert slow.reason == DROPPED and slow.dropped.is_set()
        assert [type(item) for item in _drain(slow.queue)] == [WatchEnd]  # what it had queued is dropped too
        assert hubs.watchers(1) == 1
        hubs.runner_left(1, ended=False)
        assert quick.reason == LEFT and not quick.dropped.is_set()

    asyncio.run(run())
