"""The FastAPI application: built ready to serve (database migrated, study registered) before it listens."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.routing import APIRoute
from sqlalchemy.exc import IntegrityError

from backend.server.db.engine import Database, sqlite_file
from backend.server.db.migrate import upgrade_database
from backend.server.episodes.service import EpisodeService
from backend.server.errors import install_error_handlers
from backend.server.middleware import BodySizeLimit, SecurityHeaders
from backend.server.protocol import LoadedProtocol, load_protocol
from backend.server.ratelimit import RateLimits
from backend.server.routes import admin, meta, participant
from backend.server.services.studies import ProtocolCache, register_study
from backend.server.settings import Settings, loose_mode
from backend.server.state import ServerState
from backend.server.ws import route as stream
from backend.server.ws import watch

DOCS_PATH = "/docs"


def _operation_id(route: APIRoute) -> str:
    """Operation ids are the route functions' names (``enter_study``), so a generated client reads well."""
    return route.name


def _register(db: Database, loaded: LoadedProtocol) -> None:
    """Register the protocol's study; instances starting together on a fresh database may both insert it.

    The loser's insert fails on the unique slug once the winner commits; its second try finds the row.
    """
    for attempt in range(2):
        try:
            with db.session(write=True) as session:
                register_study(session, loaded)
            return
        except IntegrityError:
            if attempt:
                raise


def _private_database_file(url: str) -> None:
    """Refuse a SQLite file that other users may read: it holds every participant's answers."""
    path = sqlite_file(url)
    if path is not None and path.exists():
        mode = loose_mode(path)
        if mode is not None:
            raise ValueError(f"{path} may be read by other users (mode {mode}): run chmod 600 {path}")


def create_app(settings: Settings | None = None, loaded: LoadedProtocol | None = None) -> FastAPI:
    """Migrate the database, register the protocol's study and return the app (raises on any setup problem)."""
    settings = settings or Settings()
    loaded = loaded or load_protocol(settings.protocol_path)
    admin_token, _ = settings.ensure_admin_token()
    _private_database_file(settings.resolved_database_url)
    db = Database(settings.resolved_database_url, busy_timeout_s=settings.sqlite_busy_timeout_s)
    upgrade_database(db.engine)
    _register(db, loaded)

    episodes = EpisodeService(settings)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        episodes.start()
        try:
            yield
        finally:
            episodes.stop()
            db.dispose()

    app = FastAPI(
        title="Interject study server",
        version="1",
        summary="Participants take part in preference-querying driving studies; researchers watch and export.",
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
        docs_url=DOCS_PATH if settings.api_docs else None,
        redoc_url=None,
    )
    app.state.interject = ServerState(
        settings=settings,
        db=db,
        protocols=ProtocolCache(),
        admin_token=admin_token,
        study_slug=loaded.protocol.slug,
        limits=RateLimits(settings),
        episodes=episodes,
    )
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes, timeout_s=settings.request_body_timeout_s)
    app.add_middleware(  # outermost: the limits' own refusals carry the headers too
        SecurityHeaders, https=settings.serves_https, docs_path=DOCS_PATH if settings.api_docs else None
    )
    app.include_router(meta.router)
    app.include_router(participant.router)
    app.include_router(admin.router)
    app.include_router(stream.router)
    app.include_router(watch.router)
    return app
