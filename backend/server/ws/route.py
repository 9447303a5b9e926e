"""The episode WebSocket route: authenticate the first message, then hand the socket to a runner.

``/api/v1/participant/episodes/{episode_id}/stream``. The participant token travels in the first message
(``{"type": "auth", "token": ...}``), never in the URL, so it stays out of access logs and browser history.
Every refusal closes the socket with ``4000 + status`` (errors.py) and a reason ``"<code>: <detail>"``.
"""

from __future__ import annotations

import asyncio
import logging
import re

from fastapi import APIRouter, WebSocket
from starlette.websockets import WebSocketDisconnect

from backend.server.episodes import store
from backend.server.episodes.runner import Connection, EpisodeRunner
from backend.server.episodes.workers import WorkerError
from backend.server.errors import AuthenticationError, NotFoundError, ServerError
from backend.server.ratelimit import client_address
from backend.server.state import ServerState
from backend.server.ws.messages import AuthMessage, CloseCode, CloseReason, close_reason

router = APIRouter()
logger = logging.getLogger("interject.episodes")

_EPISODE_ID = re.compile(r"^[0-9a-f]{24}$")


@router.websocket("/api/v1/participant/episodes/{episode_id}/stream")
async def episode_stream(websocket: WebSocket, episode_id: str) -> None:
    """Drive one episode: hello, frames, actions, queries and answers, the end (see backend/server/ws/messages.py)."""
    state: ServerState = websocket.app.state.interject
    service = state.episodes
    await websocket.accept()
    conn = Connection(websocket, state.settings.ws_max_message_bytes)
    try:
        if not service.is_started():
            await conn.close(
                CloseCode.TRY_AGAIN, close_reason(CloseReason.UNAVAILABLE, "the simulation workers are not running")
            )
            return
        if not _EPISODE_ID.match(episode_id):
            raise NotFoundError("no such episode for this participant", code="episode_not_found")
        try:
            first = await asyncio.wait_for(conn.receive(), state.settings.ws_auth_timeout_s)
        except TimeoutError:
            detail = "send {'type': 'auth', 'token': ...} first"
            await conn.close(CloseCode.AUTH_TIMEOUT, close_reason(CloseReason.AUTH_TIMEOUT, detail))
            return
        if not isinstance(first, AuthMessage):
            raise AuthenticationError("the first message must be {'type': 'auth', 'token': ...}", code="missing_token")
        client = client_address(websocket.client)
        state.limits.check_authentication(client)
        try:
            access = await asyncio.to_thread(store.authenticate, state.db, state.protocols, first.token, episode_id)
        except AuthenticationError:
            state.limits.record_failed_authentication(client)
            raise
        await EpisodeRunner(conn, state, service, access).run()
    except WebSocketDisconnect:
        return
    except ServerError as exc:
        await conn.close(exc.close_code, close_reason(exc.code, exc.detail))
    except WorkerError as exc:
        logger.warning("episode %s: %s", episode_id, exc)
        await conn.close(
            CloseCode.SIMULATION_FAILED, close_reason(CloseReason.SIMULATION_FAILED, "reconnect to resume the drive")
        )
