"""``interject`` commands for user studies: serve, simulated participants, reports, protocols, the database."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

protocol_app = typer.Typer(help="Study protocols: check a file, print the JSON Schema.", no_args_is_help=True)
db_app = typer.Typer(help="The study database: migrations (Alembic).", no_args_is_help=True)


def report(
    db: Annotated[str, typer.Option(help="Study database URL, or an export zip or folder.")],
    out: Annotated[Path, typer.Option(help="Folder for Table I, the tests, the plots and report.html.")],
    study: Annotated[str | None, typer.Option(help="Study slug (needed when the source holds several).")] = None,
    real_only: Annotated[bool, typer.Option(help="Leave out simulated participants (interject bots).")] = False,
    include_pilots: Annotated[
        bool, typer.Option(help="Keep the pilot participants (pilot links), whom the report leaves out by default.")
    ] = False,
) -> None:
    """Table I (Markdown, LaTeX, CSV), the Wilcoxon tests, plots and an HTML report from a study's data."""
    from analysis.report import write_report

    result = write_report(db, out, study, real_only=real_only, include_pilots=include_pilots)
    typer.echo((out / "table1.md").read_text())
    typer.echo(f"wrote {len(result.files)} files to {out}")


def replay(
    db: Annotated[str, typer.Option(help="Study database URL (the server's INTERJECT_DATABASE_URL).")],
    study: Annotated[str, typer.Option(help="Study slug.")],
    episode: Annotated[str, typer.Option(help="The episode's public id (episodes.public_id) or row id.")],
    out: Annotated[Path, typer.Option(help="MP4 file to write.")],
    model_dir: Annotated[
        Path | None, typer.Option(help="Driving artifact the drive used (default: the server's INTERJECT_MODEL_DIR).")
    ] = None,
    query_hold_s: Annotated[
        float, typer.Option(min=0.1, max=60.0, help="How long the video shows each query [s].")
    ] = 2.0,
    stock_road: Annotated[
        bool, typer.Option(help="Simulate with stock highway-env (the server's INTERJECT_FAST_ROAD=false).")
    ] = False,
) -> None:
    """Re-simulate a stored drive from its seed and stored decisions and write what the participant saw as an
    MP4, with each query's options, answer and response time marked."""
    from backend.server.db.engine import Database
    from backend.server.episodes.replay import load_episode, replay_episode
    from backend.server.episodes.sim import ReplayMismatchError
    from backend.server.episodes.video import write_video
    from backend.server.errors import ServerError
    from backend.server.settings import Settings
    from models.artifacts import ArtifactError

    database = Database(db)
    try:
        stored = load_episode(database, study, episode, fast_road=not stock_road)
        result = replay_episode(stored, model_dir or Settings().model_dir)
        result.check_stored_frames()
        summary = write_video(result, out, query_hold_s)
    except (ServerError, ReplayMismatchError, ArtifactError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    finally:
        database.dispose()
    typer.echo(
        f"episode {stored.public_id} ({stored.status}): {len(result.steps)} steps, {summary.queries} queries, "
        f"ego frames equal to the stored ones; wrote {summary.frames} frames "
        f"({summary.width} x {summary.height}) to {summary.path}"
    )


def bots(
    url: Annotated[str, typer.Option(help="Base URL of the running study server, e.g. http://127.0.0.1:8000.")],
    study: Annotated[str, typer.Option(help="Study slug.")],
    n: Annotated[int, typer.Option("-n", help="Number of simulated participants.")] = 2,
    teacher: Annotated[
        str,
        typer.Option(
            help="How the bots answer, as key=value pairs (analysis.teacher.parse_teacher): beta, mistake, "
            "indifference, rt_median, rt_sigma; e.g. 'beta=5,mistake=0.1'. Default: beta 10, no mistakes.",
        ),
    ] = "",
    answer_time_scale: Annotated[
        float, typer.Option(help="Fraction of the teacher's response times the bots wait (1 = real time).")
    ] = 0.2,
    concurrency: Annotated[int, typer.Option(help="Bots taking part at the same time.")] = 2,
    seed: Annotated[int, typer.Option(help="Seed of the bots' personas, answers and noise.")] = 0,
    admin_token: Annotated[
        str | None, typer.Option(help="Admin token (default: INTERJECT_ADMIN_TOKEN or var/admin_token).")
    ] = None,
    state: Annotated[
        Path | None, typer.Option(help="Bots' link codes, for resuming (default: var/bots/<study>-seed<S>.json).")
    ] = None,
) -> None:
    """Simulated participants, marked synthetic, that take part through the server's HTTP and WebSocket API."""
    import asyncio

    from analysis.bots import BotSettings, run_bots, summary_lines
    from analysis.teacher import parse_teacher

    token = admin_token or _local_admin_token()
    try:
        settings = BotSettings(
            base_url=url.rstrip("/"),
            slug=study,
            seed=seed,
            teacher=parse_teacher(teacher),
            answer_time_scale=answer_time_scale,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--teacher") from exc
    results = asyncio.run(run_bots(settings, n, token, concurrency, state))
    for line in summary_lines(results):
        typer.echo(line)
    if any(result.status != "completed" for result in results):
        raise typer.Exit(1)


def _local_admin_token() -> str:
    """The admin token this machine's server uses (its settings, or the token file it generated)."""
    from backend.server.settings import Settings

    settings = Settings()
    if settings.admin_token is not None:
        return settings.admin_token.get_secret_value()
    if settings.admin_token_file.is_file():
        return settings.admin_token_file.read_text(encoding="utf-8").strip()
    raise typer.BadParameter("no admin token: pass --admin-token (the server prints it at its first start)")


@protocol_app.command("validate")
def protocol_validate(
    file: Annotated[Path, typer.Argument(help="Protocol YAML file.")],
) -> None:
    """Check a study protocol; print every problem with its line and column in the file."""
    from backend.server.commands import validate_protocol_file

    raise typer.Exit(validate_protocol_file(file))


@protocol_app.command("schema")
def protocol_schema(
    out: Annotated[Path | None, typer.Option(help="File to write (default: standard output).")] = None,
) -> None:
    """Print the JSON Schema of study protocols (committed as study_protocols/protocol.schema.json)."""
    from backend.server.commands import print_protocol_schema

    print_protocol_schema(out)


@db_app.command("upgrade")
def db_upgrade(
    db: Annotated[str | None, typer.Option(help="Database URL (default: INTERJECT_DATABASE_URL or SQLite).")] = None,
) -> None:
    """Migrate the database to the newest schema (deployments run this once before the app instances start)."""
    from backend.server.commands import upgrade_database_command

    upgrade_database_command(db)


@db_app.command("current")
def db_current(
    db: Annotated[str | None, typer.Option(help="Database URL (default: INTERJECT_DATABASE_URL or SQLite).")] = None,
) -> None:
    """Print the database's schema revision and the newest one shipped (exit 1 when they differ)."""
    from backend.server.commands import current_database_command

    raise typer.Exit(current_database_command(db))


def serve(
    protocol: Annotated[
        Path | None, typer.Option(help="Study protocol YAML (default: study_protocols/demo.yaml).")
    ] = None,
    db: Annotated[str | None, typer.Option(help="Database URL (default: SQLite under var/).")] = None,
    host: Annotated[str | None, typer.Option(help="Interface to listen on (default 127.0.0.1).")] = None,
    port: Annotated[int | None, typer.Option(help="TCP port (default 8000).")] = None,
) -> None:
    """Run the study server: migrate the database, register the protocol's study, print the links, serve."""
    from backend.server.commands import serve as run_server

    run_server(protocol, db, host, port)
