"""Health check and the participant entry page (served from the frontend build when there is one)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import FileResponse, HTMLResponse, Response

from backend.server.db.migrate import current_revision
from backend.server.deps import StateDep
from backend.server.schemas import HealthPublic
from backend.server.settings import PROJECT_ROOT

router = APIRouter(tags=["meta"])

FRONTEND_INDEX = PROJECT_ROOT / "frontend" / "dist" / "index.html"


@router.get("/api/v1/health", response_model=HealthPublic)
def get_health(state: StateDep) -> HealthPublic:
    """The server is up and its database answers."""
    return HealthPublic(status="ok", database=state.db.dialect, revision=current_revision(state.db.engine))


@router.get("/s/{slug}", include_in_schema=False)
@router.get("/admin", include_in_schema=False)
def browser_entry() -> Response:
    """The single-page app handles /s/<slug> (participants) and /admin (researchers)."""
    if FRONTEND_INDEX.is_file():
        return FileResponse(FRONTEND_INDEX)
    return HTMLResponse(
        "<!doctype html><title>Interject</title><p>The browser interface is not built on this server. "
        'The API is documented at <a href="/docs">/docs</a>.</p>',
        status_code=503,
    )
