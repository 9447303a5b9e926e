"""Replays for the dashboard: stored drives re-simulated in their own processes, a few at a time.

A replay renders every frame of a drive (seconds of CPU), so it runs neither on the event loop nor on the
simulation workers (that would stall the drives they run) but in a small spawned process pool of
``replay_concurrency`` processes; a request beyond that many replays in flight is refused at once (429
``replays_busy``) rather than queued. The database is read here (:func:`~.replay.load_episode`, in a
thread); the child only simulates, and sends back plain records (errors as tuples, since pickling would
lose their codes).
"""

from __future__ import annotations

import asyncio
import struct
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from backend.server.db.engine import Database
from backend.server.episodes.replay import Replay, StoredEpisode, load_episode, replay_episode
from backend.server.episodes.sim import ReplayMismatchError
from backend.server.errors import ConflictError, RateLimitedError
from backend.server.ws.messages import FrameHeader, FrameKind

FRAME_LENGTH = struct.Struct(">I")
"""Each frame of a replay's body: its length (u32, big-endian), then the binary message the live stream sent."""
MEDIA_TYPE = "application/vnd.interject.frames"


def _replay_job(stored: StoredEpisode, model_dir: str) -> Replay | tuple[str, str]:
    """In the child: the replay, checked against the stored ego rows, or ``(code, detail)`` of a refusal."""
    try:
        replay = replay_episode(stored, Path(model_dir))
        replay.check_stored_frames()
    except ConflictError as exc:
        return exc.code, exc.detail
    except ReplayMismatchError as exc:
        return "replay_mismatch", f"the replay differs from the stored drive: {exc}"
    return replay


def frame_messages(replay: Replay) -> list[bytes]:
    """The binary messages a participant's socket was sent for these pictures: the still, then every live frame."""
    messages = [FrameHeader(FrameKind.STILL, 0, 0).pack(replay.still)]
    for step in replay.steps:
        messages += [FrameHeader(FrameKind.LIVE, i, step.step).pack(image) for i, image in enumerate(step.frames)]
    return messages


def pack_frames(messages: list[bytes]) -> bytes:
    """One body of length-prefixed messages (:data:`FRAME_LENGTH`)."""
    return b"".join(FRAME_LENGTH.pack(len(message)) + message for message in messages)


def unpack_frames(body: bytes) -> list[bytes]:
    """The messages of :func:`pack_frames` (ValueError on a truncated body)."""
    messages, offset = [], 0
    while offset < len(body):
        if offset + FRAME_LENGTH.size > len(body):
            raise ValueError("truncated frame length")
        (length,) = FRAME_LENGTH.unpack_from(body, offset)
        offset += FRAME_LENGTH.size
        if offset + length > len(body):
            raise ValueError("truncated frame")
        messages.append(body[offset : offset + length])
        offset += length
    return messages


class ReplayPool:
    """At most ``size`` replays at once, each in a process of its own (spawned on first use, then kept)."""

    def __init__(self, model_dir: Path, size: int, fast_road: bool = True) -> None:
        self.model_dir = Path(model_dir)
        self.size = size
        self.fast_road = fast_road
        self._executor: ProcessPoolExecutor | None = None
        self._in_flight = 0

    @property
    def in_flight(self) -> int:
        return self._in_flight

    async def replay(self, db: Database, slug: str, episode_id: str) -> Replay:
        """Re-simulate episode ``episode_id`` of study ``slug`` (404/409 as :func:`load_episode`; 409 if the
        model changed or the replay differs from what was stored; 429 while ``size`` replays run)."""
        if self._in_flight >= self.size:
            raise RateLimitedError(
                f"{self.size} replays are running already; try again in a few seconds",
                code="replays_busy",
                retry_after_s=5,
            )
        self._in_flight += 1  # only the event loop counts, so no lock
        try:
            stored = await asyncio.to_thread(load_episode, db, slug, episode_id, self.fast_road)
            if self._executor is None:
                self._executor = ProcessPoolExecutor(self.size, mp_context=get_context("spawn"))
            loop = asyncio.get_running_loop()
            outcome = await loop.run_in_executor(self._executor, _replay_job, stored, str(self.model_dir))
        finally:
            self._in_flight -= 1
        if isinstance(outcome, tuple):
            code, detail = outcome
            raise ConflictError(detail, code=code)
        return outcome

    def stop(self) -> None:
        """End the replay processes (a replay in flight is abandoned)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
