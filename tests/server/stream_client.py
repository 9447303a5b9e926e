"""A scripted browser for the episode WebSocket: authenticates, starts, watches frames, answers queries."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from backend.server.ws.messages import ACTION_NAMES, FrameHeader, FrameKind


def lower_action(query: dict[str, Any]) -> str:
    """A deterministic participant: always prefers the option with the lower action index (whatever the side)."""
    left, right = (ACTION_NAMES.index(query[side]["action"]) for side in ("left", "right"))
    return "left" if left < right else "right"


@dataclass
class Drive:
    """What one connection saw and sent."""

    hello: dict[str, Any] | None = None
    texts: list[dict[str, Any]] = field(default_factory=list)
    live_frames: list[tuple[int, int]] = field(default_factory=list)
    live_images: list[bytes] = field(default_factory=list)
    """The encoded picture of each live frame, in order (what the participant saw)."""
    still: bytes | None = None
    frame_times: list[float] = field(default_factory=list)
    previews: dict[str, int] = field(default_factory=dict)
    answers: list[dict[str, Any]] = field(default_factory=list)
    acks: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, Any] | None = None
    close_code: int | None = None
    close_reason: str = ""


def stream_path(episode_id: str) -> str:
    return f"/api/v1/participant/episodes/{episode_id}/stream"


@contextmanager
def open_stream(ws_url: str, episode_id: str, token: str | None) -> Iterator[ClientConnection]:
    """A connection to the episode's stream, authenticated with ``token`` (None: nothing sent yet)."""
    with connect(ws_url + stream_path(episode_id), max_size=2**22, open_timeout=30) as ws:
        if token is not None:
            ws.send(json.dumps({"type": "auth", "token": token}))
        yield ws


def drive(
    ws_url: str,
    episode_id: str,
    token: str,
    choose: Callable[[dict[str, Any]], str | None] = lower_action,
    *,
    stop_after_answers: int | None = None,
    stop_after_steps: int | None = None,
    on_live_frame: Callable[[int, int], None] | None = None,
    timeout_s: float = 120,
) -> Drive:
    """Drive until the episode ends or the socket closes (or a stop condition: then the socket is just closed).

    ``choose`` picks a side for each query (None: never answer it).
    """
    result = Drive()
    deadline = time.monotonic() + timeout_s
    query: dict[str, Any] | None = None
    with open_stream(ws_url, episode_id, token) as ws:
        try:
            while time.monotonic() < deadline:
                message = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
                if isinstance(message, bytes):
                    header, image = FrameHeader.unpack(message)
                    if header.kind is FrameKind.STILL:
                        result.still = image
                    if header.kind is FrameKind.LIVE:
                        result.live_frames.append((header.step, header.index))
                        result.live_images.append(image)
                        result.frame_times.append(time.monotonic())
                        if on_live_frame is not None:
                            on_live_frame(header.step, header.index)
                        if stop_after_steps is not None and header.step >= stop_after_steps and header.index == 14:
                            return result
                    elif header.kind in (FrameKind.PREVIEW_LEFT, FrameKind.PREVIEW_RIGHT):
                        key = f"{header.step}-{header.sub}-{header.kind.name}"
                        result.previews[key] = result.previews.get(key, 0) + 1
                    if query is not None and _previews_complete(result, query):
                        _answer(ws, result, query, choose)
                        query = None
                        if stop_after_answers is not None and len(result.answers) >= stop_after_answers:
                            return result
                    continue
                body = json.loads(message)
                result.texts.append(body)
                kind = body["type"]
                if kind == "hello":
                    result.hello = body
                    ws.send(json.dumps({"type": "start"}))
                elif kind == "query":
                    query = body
                    if _previews_complete(result, query):
                        _answer(ws, result, query, choose)
                        query = None
                        if stop_after_answers is not None and len(result.answers) >= stop_after_answers:
                            return result
                elif kind == "answer_ack":
                    result.acks.append(body)
                elif kind == "episode_end":
                    result.end = body
            raise TimeoutError("the drive did not end in time")
        except ConnectionClosed as closed:
            result.close_code = closed.rcvd.code if closed.rcvd else None
            result.close_reason = closed.rcvd.reason if closed.rcvd else ""
    return result


def _previews_complete(result: Drive, query: dict[str, Any]) -> bool:
    step, sub = query["query_id"][1:].split("-")
    return all(
        result.previews.get(f"{step}-{sub}-PREVIEW_{side.upper()}", 0) >= query[side]["preview_frames"]
        for side in ("left", "right")
    )


def _answer(ws: ClientConnection, result: Drive, query: dict[str, Any], choose: Callable[[dict], str | None]) -> None:
    side = choose(query)
    if side is None:
        return
    shown = time.time() * 1000
    answer = {
        "type": "answer",
        "query_id": query["query_id"],
        "side": side,
        "shown_at_ms": shown,
        "answered_at_ms": shown + 250.0,
    }
    ws.send(json.dumps(answer))
    result.answers.append({**answer, "left": query["left"]["action"], "right": query["right"]["action"]})
