"""The stream's close codes and reasons: one enum (backend.server.ws.messages) that both sides name.

The browser maps reasons and codes to what it does in ``frontend/src/drive/protocol.ts`` (typed by the
generated ``CloseReason`` and ``CloseCode``, so tsc checks it too); the server closes with the enums. These
tests read both sides' sources, so a reason added on one side only fails here without Node.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from backend.server import errors
from backend.server.ws.messages import CloseCode, CloseReason

ROOT = Path(__file__).resolve().parents[3]
BROWSER_PROTOCOL = ROOT / "frontend" / "src" / "drive" / "protocol.ts"
SERVER = ROOT / "backend" / "server"
ENUM_MODULE = SERVER / "ws" / "messages.py"
CLOSING_CALLS = {"close", "stop"}


def ts_object_keys(source: str, name: str) -> set[str]:
    """The keys of the object literal ``export const <name>: ... = { ... };`` in TypeScript source."""
    match = re.search(rf"export const {name}\b[^=]*=\s*\{{(?P<body>.*?)\n\}};", source, re.S)
    if match is None:
        raise AssertionError(f"no object literal {name} in the source")
    return set(re.findall(r"^\s*\"?([A-Za-z0-9_]+)\"?\s*:", match.group("body"), re.M))


def contract_problems(source: str) -> list[str]:
    """What the browser's tables name that the enums do not, and the reasons the browser lacks."""
    reasons = {str(reason) for reason in CloseReason}
    codes = {str(int(code)) for code in CloseCode}
    browser_reasons = ts_object_keys(source, "REASON_ACTIONS")
    browser_codes = ts_object_keys(source, "CODE_ACTIONS")
    problems = [f"the browser handles reason {r!r}, the server has no such reason" for r in browser_reasons - reasons]
    problems += [f"the server names reason {r!r}, the browser does not handle it" for r in reasons - browser_reasons]
    problems += [f"the browser handles code {c}, the server has no such code" for c in browser_codes - codes]
    return sorted(problems)


def hand_written_closes(source: str, filename: str) -> list[str]:
    """Closes not named through the enums: a string constant equal to a reason, a literal close code."""
    reasons = {str(reason) for reason in CloseReason}
    problems = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            head = node.value.split(":", 1)[0]
            if head in reasons:
                problems.append(f"{filename}:{node.lineno}: reason {head!r} as a string, not CloseReason")
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in CLOSING_CALLS
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, int)
        ):
            problems.append(f"{filename}:{node.lineno}: close code {node.args[0].value} as a number, not CloseCode")
    return problems


def test_the_browser_handles_exactly_the_servers_reasons():
    assert contract_problems(BROWSER_PROTOCOL.read_text(encoding="utf-8")) == []


def test_the_server_names_closes_only_through_the_enums():
    problems = []
    for path in sorted(SERVER.rglob("*.py")):
        if path != ENUM_MODULE:
            problems += hand_written_closes(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert problems == []


def test_every_refusal_has_a_close_code():
    refusals = [
        kind for kind in vars(errors).values() if isinstance(kind, type) and issubclass(kind, errors.ServerError)
    ]
    assert len(refusals) > 5
    for kind in refusals:
        assert kind("refused").close_code == 4000 + kind.status_code  # CloseCode(...) raises for an unknown one


BROWSER_FIXTURE = """
export const REASON_ACTIONS: Record<CloseReason, CloseAction> = {
  episode_end: "done",
  episode_taken_over: "taken_over",
  episode_busy: "reconnect",
  model_changed: "fatal",
  unavailable: "reconnect",
  auth_timeout: "fatal",
  {extra}
};

export const CODE_ACTIONS: Partial<Record<CloseCode, CloseAction>> = {
  4401: "session_lost",
  4999: "fatal",
};
"""


def test_the_contract_bites_on_a_browser_that_drifted():
    source = BROWSER_FIXTURE.replace("{extra}", 'episode_paused: "reconnect",')
    assert contract_problems(source) == [
        "the browser handles code 4999, the server has no such code",
        "the browser handles reason 'episode_paused', the server has no such reason",
        "the server names reason 'simulation_failed', the browser does not handle it",
    ]


SERVER_FIXTURE = """
async def refuse(conn):
    await conn.close(4409, "episode_busy: retry soon")
    await conn.close(CloseCode.CONFLICT, close_reason(CloseReason.EPISODE_BUSY, "retry soon"))
"""


def test_the_contract_bites_on_a_server_that_writes_closes_by_hand():
    assert hand_written_closes(SERVER_FIXTURE, "fixture.py") == [
        "fixture.py:3: close code 4409 as a number, not CloseCode",
        "fixture.py:3: reason 'episode_busy' as a string, not CloseReason",
    ]


@pytest.mark.parametrize("missing", ["REASON_ACTIONS", "CODE_ACTIONS"])
def test_a_browser_without_its_tables_fails_loudly(missing):
    source = BROWSER_FIXTURE.replace("{extra}", "").replace(missing, "RENAMED")
    with pytest.raises(AssertionError, match=missing):
        contract_problems(source)
