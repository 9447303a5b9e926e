"""How a bot reads the server's close of the episode stream: give up, or re-enter and resume.

The bots never import the server (they talk to it as a browser does), so the close codes and reasons they
name are checked against the committed ``backend/server/ws/stream.schema.json``, the file the browser's
types are generated from: a code or reason the schema lacks (renamed or dropped on the server) fails at
import, rather than silently turning a refusal into endless retries or the reverse.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TypeVar

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "backend" / "server" / "ws" / "stream.schema.json"


Value = TypeVar("Value", int, str)


class SchemaMismatchError(RuntimeError):
    """The bots name a close code or reason that the stream's committed schema does not."""


def schema_enum(name: str, schema_path: Path = SCHEMA_PATH) -> frozenset[int | str]:
    """The values of the enum ``name`` (``CloseCode``, ``CloseReason``) in the stream's schema."""
    definitions = json.loads(schema_path.read_text())["$defs"]
    return frozenset(definitions[name]["enum"])


def known(values: Iterable[Value], enum: str, schema_path: Path = SCHEMA_PATH) -> frozenset[Value]:
    """``values``, each checked to be one of the schema's ``enum``."""
    chosen = frozenset(values)
    unknown = sorted(str(value) for value in chosen - schema_enum(enum, schema_path))
    if unknown:
        raise SchemaMismatchError(f"{', '.join(unknown)}: not a {enum} of {schema_path}")
    return chosen


REFUSED_CODES = known((4400, 4401, 4404, 4413, 4422), "CloseCode")
"""Closes that a retry cannot mend: malformed, no or unknown token, not this participant's, too large, invalid."""
(CONFLICT,) = known((4409,), "CloseCode")
"""The episode is over, past its page, or run elsewhere: a refusal unless the reason says to retry."""
RETRY_REASONS = known(("episode_busy",), "CloseReason")
"""Conflicts that pass: another connection's lease runs out soon."""


def is_refusal(code: int, reason: str) -> bool:
    """Whether the close ends the drive for good (else the bot re-enters and resumes it)."""
    if code in REFUSED_CODES:
        return True
    return code == CONFLICT and reason.split(":", 1)[0] not in RETRY_REASONS
