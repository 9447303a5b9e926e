"""A small typed client of the study server's participant and admin HTTP API and the episode WebSocket.

The bots talk to a running server only as a browser (and a researcher) would: over HTTP with httpx and the
episode stream with websockets. Nothing here imports the server; the stream's message shapes are those of
``backend/server/ws/stream.schema.json`` (protocol version :data:`PROTOCOL_VERSION`; a test checks it against
the server's).
"""

from __future__ import annotations

import statistics
import struct
import time
from dataclasses import dataclass
from typing import Any

import httpx

PROTOCOL_VERSION = 2
FRAME_HEADER = struct.Struct(">BBHIHH")
"""Binary frame header: version u8, kind u8 (0 live, 1 preview left, 2 preview right, 3 still), index u16,
step u32, sub u16, reserved u16."""
PREVIEW_KINDS = {1: "left", 2: "right"}

JSON = dict[str, Any]


class ServerError(RuntimeError):
    """The server refused a request: its status and stable error code (``{"error": ..., "detail": ...}``)."""

    def __init__(self, status: int, error: str, detail: str) -> None:
        super().__init__(f"{status} {error}: {detail}")
        self.status = status
        self.error = error


@dataclass(frozen=True)
class Frame:
    kind: int
    index: int
    step: int
    sub: int


def parse_frame(message: bytes) -> Frame:
    """The header of a binary stream message (the image after it is not needed by a bot)."""
    version, kind, index, step, sub, _ = FRAME_HEADER.unpack_from(message)
    if version != PROTOCOL_VERSION:
        raise ValueError(f"frame of protocol version {version}, expected {PROTOCOL_VERSION}")
    return Frame(kind, index, step, sub)


def stream_url(base_url: str, episode_id: str) -> str:
    """``ws(s)://.../api/v1/participant/episodes/<id>/stream`` on the server at ``base_url``."""
    scheme, rest = base_url.rstrip("/").split("://", 1)
    return f"{'wss' if scheme == 'https' else 'ws'}://{rest}/api/v1/participant/episodes/{episode_id}/stream"


class StudyClient:
    """The HTTP routes a participant's browser and the researcher's dashboard call."""

    def __init__(self, http: httpx.AsyncClient) -> None:
        self.http = http

    async def _call(self, method: str, path: str, token: str | None = None, body: JSON | None = None) -> Any:
        headers = {"Authorization": f"Bearer {token}"} if token is not None else {}
        response = await self.http.request(method, path, json=body, headers=headers)
        if response.status_code >= 400:
            try:
                payload = response.json()
            except ValueError:
                payload = {}
            raise ServerError(response.status_code, payload.get("error", "error"), payload.get("detail", response.text))
        return response.json()

    async def create_synthetic_links(self, slug: str, count: int, admin_token: str, note: str) -> list[str]:
        """One-time links marked synthetic (the researcher's path): their codes."""
        body = {"count": count, "note": note, "synthetic": True}
        links = await self._call("POST", f"/api/v1/admin/studies/{slug}/links", admin_token, body)
        return [link["code"] for link in links["links"]]

    async def enter(self, slug: str, link_code: str, resume_token: str | None = None) -> tuple[str, JSON]:
        """Enter (or re-enter: the same code resumes the same participant): the new token and the state.

        A re-entry sends the token the bot holds (``resume_token``): the proof a server asks for before it
        hands over a session that is still live.
        """
        body: JSON = {"link_code": link_code}
        if resume_token is not None:
            body["resume_token"] = resume_token
        entry = await self._call("POST", f"/api/v1/studies/{slug}/entries", body=body)
        return entry["token"], entry["state"]

    async def state(self, token: str) -> JSON:
        return await self._call("GET", "/api/v1/participant/state", token)

    async def consent(self, token: str, page_time_ms: float) -> JSON:
        return await self._call(
            "POST", "/api/v1/participant/consent", token, {"agree": True, "page_time_ms": page_time_ms}
        )

    async def acknowledge(self, token: str, page_id: str, page_time_ms: float) -> JSON:
        return await self._call(
            "POST", f"/api/v1/participant/pages/{page_id}/ack", token, {"page_time_ms": page_time_ms}
        )

    async def screen(self, token: str, page_time_ms: float, pings: int = 5) -> JSON:
        """The connection check as the browser runs it: the median round trip of ``pings`` pings and the
        download's throughput (one round trip taken off), measured for real; a desktop viewport, no touch."""
        headers = {"Authorization": f"Bearer {token}"}
        trips = []
        for _ in range(pings):
            sent = time.perf_counter()
            (await self.http.get("/api/v1/participant/screening/ping", headers=headers)).raise_for_status()
            trips.append((time.perf_counter() - sent) * 1000)
        round_trip_ms = statistics.median(trips)
        started = time.perf_counter()
        download = await self.http.get("/api/v1/participant/screening/download", headers=headers)
        download.raise_for_status()
        transfer_ms = max((time.perf_counter() - started) * 1000 - round_trip_ms, 1.0)
        body = {
            "round_trip_ms": round(round_trip_ms, 3),
            "throughput_mbit_s": round(len(download.content) * 8 / (transfer_ms * 1000), 3),
            "viewport_width_px": 1280,
            "viewport_height_px": 720,
            "touch_only": False,
            "page_time_ms": page_time_ms,
        }
        return await self._call("POST", "/api/v1/participant/screening", token, body)

    async def submit(self, token: str, page_id: str, answers: JSON, page_time_ms: float) -> JSON:
        body = {"answers": answers, "page_time_ms": page_time_ms}
        return await self._call("POST", f"/api/v1/participant/surveys/{page_id}", token, body)
