"""What the ``interject protocol`` and ``interject serve`` commands do (backend/cli/study.py only parses options)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, TextIO

import typer

from backend.server.protocol import Protocol, ProtocolError, load_protocol, protocol_json_schema_text


def protocol_warnings(protocol: Protocol) -> list[str]:
    """What a protocol allows that the server will refuse (it still loads: the study may run without it)."""
    warnings = []
    if protocol.entry.prolific and protocol.entry.prolific_study_id is None:
        warnings.append(
            "entry.prolific is on but entry.prolific_study_id is not set: Prolific links are refused until it "
            "names your Prolific study's id (the STUDY_ID in its links)"
        )
    return warnings


def validate_protocol_file(path: Path) -> int:
    """Print every problem of a protocol file with its line and column; return the exit status."""
    try:
        loaded = load_protocol(path)
    except ProtocolError as exc:
        for problem in exc.problems:
            typer.echo(problem.format(str(path)), err=True)
        typer.echo(f"{path}: {len(exc.problems)} problem(s)", err=True)
        return 1
    protocol = loaded.protocol
    minutes = protocol.driving_time_s() / 60
    typer.echo(
        f"{path}: ok: study {protocol.slug!r}, {len(protocol.conditions)} conditions x "
        f"{protocol.episodes.per_condition} episode(s) of {protocol.episodes.duration_s:g} s "
        f"({minutes:.1f} min of driving per participant), sha256 {loaded.sha256}"
    )
    for warning in protocol_warnings(protocol):
        typer.echo(f"{path}: warning: {warning}", err=True)
    return 0


def print_protocol_schema(out: Path | None) -> None:
    """Write the protocol JSON Schema to ``out`` (or standard output)."""
    text = protocol_json_schema_text()
    if out is None:
        typer.echo(text, nl=False)
    else:
        out.write_text(text, encoding="utf-8")


def _database_url(db: str | None) -> str:
    """The URL given, else the settings' (INTERJECT_DATABASE_URL, or the SQLite default), normalised."""
    from backend.server.settings import Settings

    settings = Settings(database_url=db) if db is not None else Settings()
    return settings.resolved_database_url


def upgrade_database_command(db: str | None) -> None:
    """``interject db upgrade``: migrate, and say from which revision to which."""
    from backend.server.db.migrate import upgrade_url

    before, after = upgrade_url(_database_url(db))
    if before == after:
        typer.echo(f"database at revision {after}: up to date")
    else:
        typer.echo(f"database migrated from revision {before or '(empty)'} to {after}")


def current_database_command(db: str | None) -> int:
    """``interject db current``: 0 when the database is at the newest revision, else 1."""
    from backend.server.db.engine import make_engine
    from backend.server.db.migrate import current_revision, head_revision

    engine = make_engine(_database_url(db))
    try:
        current = current_revision(engine)
    finally:
        engine.dispose()
    head = head_revision()
    typer.echo(f"database revision {current or '(empty)'}; newest shipped {head}")
    return 0 if current == head else 1


def announce_admin_token(token: str, created: bool, path: Path, configured: bool, out: TextIO) -> None:
    """Say where the admin token is; show a token generated just now only on an interactive terminal.

    Anything else (a log file, journald, a container's log) would keep the researcher's key in clear.
    """
    if configured:
        return
    if not created:
        typer.echo(f"  admin token: in {path}", file=out)
    elif out.isatty():
        typer.echo(f"  admin token (generated now, shown once, kept in {path} with mode 600): {token}", file=out)
    else:
        typer.echo(
            f"  admin token: generated now into {path} (mode 600); not shown, the output is no terminal", file=out
        )


def _fail(message: str) -> typer.Exit:
    typer.echo(f"interject serve: {message}", err=True)
    return typer.Exit(2)


def serve(protocol: Path | None, db: str | None, host: str | None, port: int | None) -> None:
    """Check everything, migrate, register the study, print the links, then serve until interrupted."""
    import uvicorn
    from pydantic import ValidationError

    from backend.server.app import DOCS_PATH, create_app
    from backend.server.services.studies import StudyChangedError
    from backend.server.serving import header_timeout_protocol, log_config
    from backend.server.settings import Settings
    from models.artifacts import ArtifactError
    from models.driving.artifact import read_manifest

    overrides: dict[str, Any] = {"protocol_path": protocol, "database_url": db, "host": host, "port": port}
    try:
        settings = Settings(**{key: value for key, value in overrides.items() if value is not None})
        token, created = settings.ensure_admin_token()
        loaded = load_protocol(settings.protocol_path)
        manifest = read_manifest(settings.model_dir)
        app = create_app(settings, loaded)
    except ValidationError as exc:
        raise _fail("; ".join(error["msg"].removeprefix("Value error, ") for error in exc.errors())) from exc
    except ProtocolError as exc:
        raise _fail("the protocol has problems:\n" + str(exc)) from exc
    except ArtifactError as exc:
        raise _fail(f"{exc} (the episodes need the driving Q-library; set INTERJECT_MODEL_DIR)") from exc
    except (StudyChangedError, ValueError, OSError) as exc:
        raise _fail(str(exc)) from exc
    base = settings.base_url
    slug = loaded.protocol.slug
    entry = loaded.protocol.entry
    typer.echo(f"Interject: study {slug!r} (protocol sha256 {loaded.sha256[:12]}) on {settings.resolved_database_url}")
    if entry.anonymous:
        typer.echo(f"  participant link: {base}/s/{slug}")
    if entry.prolific:
        typer.echo(
            f"  Prolific study link: {base}/s/{slug}?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}"
            "&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
        )
    if entry.links:
        typer.echo(f"  one-time links: POST {base}/api/v1/admin/studies/{slug}/links")
    api = f"{base}{DOCS_PATH}" if settings.api_docs else f"{base}/openapi.json"
    typer.echo(f"  researcher link: {base}/admin   (API: {api})")
    typer.echo(f"  driving model: {settings.model_dir} (sha256 {manifest['sha256'][:12]})")
    for warning in protocol_warnings(loaded.protocol):
        typer.echo(f"  warning: {warning}")
    announce_admin_token(token, created, settings.admin_token_file, settings.admin_token is not None, sys.stdout)
    sys.stdout.flush()
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        log_config=log_config(),
        ws_max_size=settings.max_body_bytes,
        http=header_timeout_protocol(settings.request_header_timeout_s),
        proxy_headers=True,
        forwarded_allow_ips=settings.forwarded_allow_ips,
    )
