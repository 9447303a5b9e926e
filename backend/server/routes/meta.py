"""Health check and the browser pages (served from the frontend build, frontend/dist, when there is one)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from fastapi.responses import FileResponse, HTMLResponse, Response

from backend.server.db.migrate import current_revision
from backend.server.deps import StateDep
from backend.server.errors import NotFoundError
from backend.server.schemas import HealthPublic
from backend.server.settings import PROJECT_ROOT

router = APIRouter(tags=["meta"])

FRONTEND_DIST = PROJECT_ROOT / "frontend" / "dist"
FRONTEND_INDEX = FRONTEND_DIST / "index.html"
AssetName = Annotated[str, Path(pattern=r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)+$", description="A file of the build.")]


@router.get("/api/v1/health", response_model=HealthPublic)
def get_health(state: StateDep) -> HealthPublic:
    """The server is up and its database answers."""
    return HealthPublic(status="ok", database=state.db.dialect, revision=current_revision(state.db.engine))


@router.get("/s/{slug}", include_in_schema=False)
@router.get("/admin", include_in_schema=False)
def browser_entry() -> Response:
    """The single-page app handles /s/<slug> (participants) and /admin (researchers)."""
    if FRONTEND_INDEX.is_file():
        return FileResponse(FRONTEND_INDEX, headers={"Cache-Control": "no-cache"})
    return HTMLResponse(
        "<!doctype html><title>Interject</title><p>The browser interface is not built on this server. "
        'The API is described at <a href="/openapi.json">/openapi.json</a>.</p>',
        status_code=503,
    )


@router.get("/assets/{name}", include_in_schema=False)
def browser_asset(name: AssetName) -> Response:
    """A script, style sheet or image of the build; names carry a content hash, so browsers may keep them."""
    path = FRONTEND_DIST / "assets" / name
    if not path.is_file():
        raise NotFoundError("no such file in the browser build", code="asset_not_found")
    return FileResponse(path, headers={"Cache-Control": "public, max-age=31536000, immutable"})
