"""The researcher's read-only view of a running drive: ``/api/v1/admin/episodes/{episode_id}/watch``.

The admin token travels in the first message (``{"type": "auth", "token": ...}``), as on the participant's
stream, never in the URL. The socket is then sent exactly what the participant's socket is sent from
then on (text and binary frames, :mod:`backend.server.episodes.watch`), starting with the drive's
``hello`` and current picture. Nothing a watcher sends reaches the drive: every message is answered with
an ``error`` (``read_only``) and dropped.

Closes: 1000 ``episode_end`` after the drive's own ``episode_end``; 1013 ``unavailable`` when the
participant's connection ends without the drive ending (they may reconnect: watch again) or when this
watcher fell too far behind; 4409 ``other_instance`` when another server instance of the deployment runs
the drive (with round-robin routing, trying again may reach it), 4409 ``not_running`` when none does;
4401 without the admin token.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import secrets
from dataclasses import dataclass
from datetime import datetime

from fastapi import APIRouter, WebSocket
from sqlalchemy import select
from starlette.websockets import WebSocketDisconnect, WebSocketState

from backend.server.db.engine import Database
from backend.server.db.models import Episode
from backend.server.episodes.lease import database_now
from backend.server.episodes.runner import Connection
from backend.server.episodes.watch import DROPPED, ENDED, WatchEnd, Watcher
from backend.server.errors import AuthenticationError, ConflictError, NotFoundError, ServerError
from backend.server.ratelimit import client_address
from backend.server.state import ServerState
from backend.server.ws.messages import AuthMessage, CloseCode, CloseReason, ErrorMessage, close_reason

router = APIRouter()

_EPISODE_ID = re.compile(r"^[0-9a-f]{24}$")
CLOSE_TIMEOUT_S = 2.0
"""How long closing a watcher's socket may take (a dead peer must not hold the task)."""


@dataclass(frozen=True)
class _Located:
    row_id: int
    status: str
    lease_owner: str | None
    lease_live: bool


def _locate(db: Database, public_id: str) -> _Located:
    with db.session() as session:
        episode = session.scalars(select(Episode).where(Episode.public_id == public_id)).one_or_none()
        if episode is None:
            raise NotFoundError("no such episode", code="episode_not_found")
        expires: datetime | None = episode.lease_expires_at
        live = episode.lease_owner is not None and expires is not None and expires > database_now(session)
        return _Located(episode.id, episode.status.value, episode.lease_owner, live)


def _not_here(located: _Located, owner: str) -> ConflictError:
    if located.lease_live and located.lease_owner != owner:
        return ConflictError(
            f"the drive runs on another server instance ({located.lease_owner}); this one cannot show it. "
            "Try again (the proxy may route you there), or watch its replay once it has ended",
            code="other_instance",
        )
    if located.status in ("completed", "abandoned"):
        return ConflictError(f"the drive has ended ({located.status}); watch its replay", code="not_running")
    return ConflictError(
        f"the drive is not running now ({located.status}: the participant is not connected to it)",
        code="not_running",
    )


async def _send(websocket: WebSocket, watcher: Watcher, lock: asyncio.Lock) -> None:
    while True:
        message = await watcher.queue.get()
        if isinstance(message, WatchEnd):
            return
        async with lock:
            if isinstance(message, str):
                await websocket.send_text(message)
            else:
                await websocket.send_bytes(message)


async def _read(websocket: WebSocket, lock: asyncio.Lock) -> None:
    refusal = ErrorMessage(status=403, error="read_only", detail="a watcher can send nothing to the drive")
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        async with lock:
            await websocket.send_text(refusal.model_dump_json())


async def _close(conn: Connection, code: CloseCode, reason: str) -> None:
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(conn.close(code, reason), CLOSE_TIMEOUT_S)


async def _watch(conn: Connection, state: ServerState, row_id: int) -> None:
    hubs = state.episodes.watchers
    watcher = hubs.watch(row_id)
    lock = asyncio.Lock()
    tasks = [
        asyncio.create_task(_send(conn.websocket, watcher, lock)),
        asyncio.create_task(_read(conn.websocket, lock)),
        asyncio.create_task(watcher.dropped.wait()),
    ]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hubs.unwatch(row_id, watcher)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    if conn.websocket.client_state is not WebSocketState.CONNECTED:
        return
    if watcher.reason == ENDED:
        await _close(conn, CloseCode.EPISODE_END, close_reason(CloseReason.EPISODE_END))
    elif watcher.reason == DROPPED:
        detail = "this view fell too far behind the drive and was dropped; watch again"
        await _close(conn, CloseCode.TRY_AGAIN, close_reason(CloseReason.UNAVAILABLE, detail))
    elif watcher.reason is not None:
        detail = "the participant's connection ended; the drive resumes when they reconnect (watch again)"
        await _close(conn, CloseCode.TRY_AGAIN, close_reason(CloseReason.UNAVAILABLE, detail))


@router.websocket("/api/v1/admin/episodes/{episode_id}/watch")
async def watch_episode(websocket: WebSocket, episode_id: str) -> None:
    """Watch a running drive read-only: what the participant's socket is sent, from now on."""
    state: ServerState = websocket.app.state.interject
    await websocket.accept()
    conn = Connection(websocket, state.settings.ws_max_message_bytes)
    try:
        try:
            first = await asyncio.wait_for(conn.receive(), state.settings.ws_auth_timeout_s)
        except TimeoutError:
            detail = "send {'type': 'auth', 'token': ...} first"
            await _close(conn, CloseCode.AUTH_TIMEOUT, close_reason(CloseReason.AUTH_TIMEOUT, detail))
            return
        if not isinstance(first, AuthMessage):
            raise AuthenticationError("the first message must be {'type': 'auth', 'token': ...}", code="missing_token")
        client = client_address(websocket.client)
        state.limits.check_authentication(client)
        if not secrets.compare_digest(first.token.encode(), state.admin_token.encode()):
            state.limits.record_failed_authentication(client)
            raise AuthenticationError("wrong admin token", code="unknown_token")
        if not _EPISODE_ID.match(episode_id):
            raise NotFoundError("no such episode", code="episode_not_found")
        located = await asyncio.to_thread(_locate, state.db, episode_id)
        if not state.episodes.watchers.runs(located.row_id):
            raise _not_here(located, state.episodes.owner)
        await _watch(conn, state, located.row_id)
    except WebSocketDisconnect:
        return
    except ServerError as exc:
        await _close(conn, exc.close_code, close_reason(exc.code, exc.detail))
