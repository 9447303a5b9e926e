"""What the ``interject protocol`` and ``interject serve`` commands do (backend/cli.py only parses options)."""

from __future__ import annotations

from pathlib import Path

import typer

from backend.server.protocol import ProtocolError, load_protocol, protocol_json_schema_text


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
    return 0


def print_protocol_schema(out: Path | None) -> None:
    """Write the protocol JSON Schema to ``out`` (or standard output)."""
    text = protocol_json_schema_text()
    if out is None:
        typer.echo(text, nl=False)
    else:
        out.write_text(text, encoding="utf-8")
