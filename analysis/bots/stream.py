"""One drive over the episode WebSocket, as a browser does it: auth, start, watch, answer, until the end.

A query is answered once both preview clips are in (as the browser enables its buttons), after the bot's
think time; the answer's idempotency key is the query id, so an answer resent after a reconnection (the
server re-asks an open query) is stored once.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from analysis.bots.choice import Outcome, Side
from analysis.bots.client import PREVIEW_KINDS, PROTOCOL_VERSION, parse_frame, stream_url
from analysis.bots.closes import is_refusal
from analysis.bots.likert import EpisodeLog, Question

Chooser = Callable[[dict[str, Any]], Awaitable[Side]]
"""Given a query message, the side to answer (awaiting the bot's think time)."""


class DriveInterruptedError(RuntimeError):
    """The stream closed before the episode's end (lost connection, server restart): re-enter and resume."""


class DriveRefusedError(RuntimeError):
    """The server closed the stream for good (e.g. the episode is over or belongs to another page)."""


@dataclass
class DriveRecord:
    """What one drive sent and got back (a resumed drive adds to the same record)."""

    log: EpisodeLog = field(default_factory=EpisodeLog)
    answers: dict[str, Side] = field(default_factory=dict)
    """query id -> side sent."""
    acknowledged: dict[str, Side] = field(default_factory=dict)
    asked: set[str] = field(default_factory=set)
    """Query ids seen (a query re-asked after a reconnection is logged once)."""
    end: dict[str, Any] | None = None


async def drive(base_url: str, episode_id: str, token: str, choose: Chooser, record: DriveRecord) -> None:
    """Drive until ``episode_end`` (then ``record.end`` is set); raises :class:`DriveInterruptedError` otherwise."""
    try:
        async with connect(stream_url(base_url, episode_id), max_size=2**23, open_timeout=30) as ws:
            await ws.send(json.dumps({"type": "auth", "token": token, "protocol_version": PROTOCOL_VERSION}))
            await _session(ws, choose, record)
    except ConnectionClosed as closed:
        code = closed.rcvd.code if closed.rcvd else 1006
        reason = closed.rcvd.reason if closed.rcvd else ""
        if record.end is not None:
            return
        if is_refusal(code, reason):
            raise DriveRefusedError(f"{code}: {reason}") from closed
        raise DriveInterruptedError(f"{code}: {reason}") from closed
    except OSError as exc:
        raise DriveInterruptedError(str(exc)) from exc


async def _session(ws: Any, choose: Chooser, record: DriveRecord) -> None:
    query: dict[str, Any] | None = None
    previews: dict[str, int] = {"left": 0, "right": 0}
    answering: asyncio.Task | None = None
    try:
        async for message in ws:
            if isinstance(message, bytes):
                frame = parse_frame(message)
                side = PREVIEW_KINDS.get(frame.kind)
                if side is not None and query is not None:
                    previews[side] += 1
                    if answering is None and _complete(query, previews):
                        answering = asyncio.create_task(_answer(ws, query, choose, record))
                continue
            body = json.loads(message)
            kind = body["type"]
            if kind == "hello":
                await ws.send(json.dumps({"type": "start"}))
            elif kind == "action":
                record.log.lanes.append(int(body["lane"]))
                record.log.speeds_m_s.append(float(body["speed_m_s"]))
                record.log.simulated_s = float(body["t_s"]) + 1.0
            elif kind == "query":
                query, previews = body, {"left": 0, "right": 0}
                if answering is not None:
                    answering.cancel()
                answering = None
                if body["query_id"] not in record.asked:
                    record.asked.add(body["query_id"])
                    pair = frozenset((body["left"]["action"], body["right"]["action"]))
                    record.log.questions.append(
                        Question(int(body["step"]), pair, _outcome(body, "left"), _outcome(body, "right"))
                    )
                if _complete(query, previews):
                    answering = asyncio.create_task(_answer(ws, query, choose, record))
            elif kind == "answer_ack":
                record.acknowledged[body["query_id"]] = body["side"]
            elif kind == "episode_end":
                record.end = body
    finally:
        if answering is not None:
            answering.cancel()
    if record.end is None:
        raise DriveInterruptedError("the stream ended before the episode did")


def _outcome(query: dict[str, Any], side: str) -> Outcome:
    return Outcome.from_message(query[side]["outcome"])


def _complete(query: dict[str, Any], previews: dict[str, int]) -> bool:
    return all(previews[side] >= int(query[side]["preview_frames"]) for side in ("left", "right"))


async def _answer(ws: Any, query: dict[str, Any], choose: Chooser, record: DriveRecord) -> None:
    shown = time.time() * 1000
    query_id = query["query_id"]
    side = record.answers.get(query_id) or await choose(query)
    record.answers[query_id] = side
    answered = max(time.time() * 1000, shown)
    message = {
        "type": "answer",
        "query_id": query_id,
        "side": side,
        "shown_at_ms": shown,
        "answered_at_ms": answered,
        "answer_id": query_id,
    }
    await ws.send(json.dumps(message))
