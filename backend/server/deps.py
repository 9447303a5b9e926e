"""Request dependencies, in one place: routes never open sessions or read tokens themselves.

``SessionDep`` is one session per request, a writer (SQLite ``BEGIN IMMEDIATE``) for every method but
GET/HEAD; ``ParticipantDep`` resolves the bearer token to the participant it belongs to, so a route can
only ever touch that participant's data; ``AdminDep`` guards the researcher API. Both count failed
tokens against the client's address (backend/server/ratelimit.py): past its budget, 429.
"""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from datetime import datetime, timedelta
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.server.db.base import utcnow
from backend.server.db.models import Participant
from backend.server.errors import AuthenticationError
from backend.server.ratelimit import client_address
from backend.server.services.context import ParticipantContext, load_context
from backend.server.state import ServerState
from backend.server.tokens import digest

_READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

participant_bearer = HTTPBearer(
    auto_error=False, scheme_name="ParticipantToken", description="The token returned by enter_study."
)
admin_bearer = HTTPBearer(auto_error=False, scheme_name="AdminToken", description="The researcher's admin token.")


def get_state(request: Request) -> ServerState:
    return request.app.state.interject


StateDep = Annotated[ServerState, Depends(get_state)]


def get_client(request: Request) -> str:
    """The client's address (the real one behind a trusted proxy), which the per-address budgets count."""
    return client_address(request.client)


ClientDep = Annotated[str, Depends(get_client)]


def get_session(request: Request, state: StateDep) -> Iterator[Session]:
    with state.db.session(write=request.method not in _READ_METHODS) as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


def get_now() -> datetime:
    """The request's clock (a dependency so tests can move time)."""
    return utcnow()


NowDep = Annotated[datetime, Depends(get_now)]


def _bearer(credentials: HTTPAuthorizationCredentials | None, who: str) -> str:
    if credentials is None or not credentials.credentials:
        raise AuthenticationError(f"missing {who} token: send 'Authorization: Bearer <token>'", code="missing_token")
    return credentials.credentials


def get_participant(
    request: Request,
    state: StateDep,
    session: SessionDep,
    now: NowDep,
    client: ClientDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(participant_bearer)],
) -> ParticipantContext:
    token = _bearer(credentials, "participant")
    state.limits.check_authentication(client)
    writing = request.method not in _READ_METHODS
    query = select(Participant).where(Participant.token_sha256 == digest(token))
    if writing:
        query = query.with_for_update()  # one participant's concurrent submissions queue (PostgreSQL)
    participant = session.scalars(query).one_or_none()
    if participant is None:
        state.limits.record_failed_authentication(client)
        raise AuthenticationError(
            "unknown or replaced participant token (entering again issues a new one)", code="unknown_token"
        )
    if writing and now - participant.last_seen_at > timedelta(seconds=state.settings.touch_interval_s):
        participant.last_seen_at = now
    return load_context(session, participant, state.protocols)


ParticipantDep = Annotated[ParticipantContext, Depends(get_participant)]


def get_participant_id(
    state: StateDep,
    session: SessionDep,
    client: ClientDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(participant_bearer)],
) -> int:
    """The token's participant row id only, for the connection check's ping and download: one indexed read,
    nothing else, so the round trip it measures is the network's rather than the server's work."""
    token = _bearer(credentials, "participant")
    state.limits.check_authentication(client)
    participant_id = session.scalars(select(Participant.id).where(Participant.token_sha256 == digest(token))).first()
    if participant_id is None:
        state.limits.record_failed_authentication(client)
        raise AuthenticationError(
            "unknown or replaced participant token (entering again issues a new one)", code="unknown_token"
        )
    return participant_id


ParticipantIdDep = Annotated[int, Depends(get_participant_id)]


def require_admin(
    state: StateDep,
    client: ClientDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(admin_bearer)],
) -> None:
    token = _bearer(credentials, "admin")
    state.limits.check_authentication(client)
    if not secrets.compare_digest(token.encode(), state.admin_token.encode()):
        state.limits.record_failed_authentication(client)
        raise AuthenticationError("wrong admin token", code="unknown_token")


AdminDep = Depends(require_admin)
