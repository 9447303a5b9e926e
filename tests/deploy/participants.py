"""Simulated participants for the scale test: whole plans over HTTP, episodes over the socket, reconnecting.

A participant behaves as the browser does (frontend/src/drive/protocol.ts ``closeAction``): a lost
connection, a worker failure or ``episode_busy`` (another instance's lease still runs) means reconnect and
resume; HTTP requests a dead instance failed (502 from the proxy) are sent again (submissions are
idempotent on the server). Every connection is kept with its timings, so the test can say how long the
participants of a killed instance waited.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

import httpx

from backend.server.protocol import Protocol
from tests.server.stream_client import Drive, drive
from tests.server.walk import Walk, walk_participant

RECONNECT_CODES = {None, 1006, 1011, 1012, 1013}
"""Close codes after which the browser reconnects (None: the socket was cut without a close frame)."""


@dataclass
class Connection:
    """One socket of one episode: when it opened, when its first live frame came (None: refused or cut before).

    The first frame, not the hello, marks a resume: that is when the participant sees the car move again.
    Times are ``time.monotonic()``.
    """

    episode_id: str
    opened_at: float
    first_frame_at: float | None
    closed_at: float
    result: Drive


@dataclass
class Participant:
    index: int
    connections: list[Connection] = field(default_factory=list)
    walk: Walk | None = None


class RetryingTransport(httpx.HTTPTransport):
    """Sends a request again when the proxy answers 502/504 (its upstream died with the request)."""

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        for _ in range(5):
            response = super().handle_request(request)
            if response.status_code not in (502, 504):
                return response
            response.close()
            time.sleep(0.5)
        return response


def run_participant(
    index: int, base_url: str, ws_url: str, slug: str, protocol: Protocol, deadline_s: float = 240
) -> Participant:
    """Enter, answer every page and drive every episode to its end (reconnecting as needed)."""
    participant = Participant(index)
    deadline = time.monotonic() + deadline_s

    def finish(episode_id: str, token: str) -> None:
        while time.monotonic() < deadline:
            opened = time.monotonic()
            result = drive(ws_url, episode_id, token, timeout_s=max(1.0, deadline - opened))
            first_frame = result.frame_times[0] if result.frame_times else None
            participant.connections.append(Connection(episode_id, opened, first_frame, time.monotonic(), result))
            if result.end is not None:
                return
            busy = result.close_code == 4409 and result.close_reason.startswith("episode_busy")
            if result.close_code not in RECONNECT_CODES and not busy:
                raise AssertionError(f"episode {episode_id} closed {result.close_code}: {result.close_reason}")
            time.sleep(0.25)
        raise TimeoutError(f"participant {index}: episode {episode_id} did not end in time")

    with httpx.Client(base_url=base_url, timeout=30, transport=RetryingTransport()) as client:
        participant.walk = walk_participant(client, slug, {}, finish, protocol, random.Random(index))
    return participant
