"""The bots' reading of stream closes: codes and reasons from the committed schema, the server's own enums."""

from __future__ import annotations

import json

import pytest

from analysis.bots.closes import (
    CONFLICT,
    REFUSED_CODES,
    RETRY_REASONS,
    SCHEMA_PATH,
    SchemaMismatchError,
    is_refusal,
    known,
    schema_enum,
)
from backend.server.ws.messages import CloseCode, CloseReason


def test_the_schema_the_bots_read_lists_the_server_s_enums():
    assert schema_enum("CloseCode") == {int(code) for code in CloseCode}
    assert schema_enum("CloseReason") == {reason.value for reason in CloseReason}


def test_every_code_and_reason_the_bots_name_is_the_server_s():
    assert {CloseCode(code) for code in REFUSED_CODES} == {
        CloseCode.BAD_REQUEST,
        CloseCode.UNAUTHENTICATED,
        CloseCode.NOT_FOUND,
        CloseCode.PAYLOAD_TOO_LARGE,
        CloseCode.INVALID_INPUT,
    }
    assert CONFLICT == CloseCode.CONFLICT
    assert set(RETRY_REASONS) == {CloseReason.EPISODE_BUSY.value}


def test_a_code_or_reason_the_schema_lacks_fails(tmp_path):
    schema = json.loads(SCHEMA_PATH.read_text())
    schema["$defs"]["CloseReason"]["enum"].remove("episode_busy")  # as if the server renamed it
    renamed = tmp_path / "stream.schema.json"
    renamed.write_text(json.dumps(schema))
    with pytest.raises(SchemaMismatchError, match="episode_busy: not a CloseReason"):
        known(("episode_busy",), "CloseReason", renamed)
    with pytest.raises(SchemaMismatchError, match="4499: not a CloseCode"):
        known((4409, 4499), "CloseCode")


@pytest.mark.parametrize(
    ("code", "reason", "refused"),
    [
        (CloseCode.NOT_FOUND, "episode_not_found: no such episode", True),
        (CloseCode.UNAUTHENTICATED, "invalid_token: unknown token", True),
        (CloseCode.CONFLICT, "episode_ended: the drive is over", True),
        (CloseCode.CONFLICT, "episode_taken_over: opened in another window", True),
        (CloseCode.CONFLICT, "episode_busy: another connection runs this drive", False),
        (CloseCode.TRY_AGAIN, "unavailable: the simulation workers are not running", False),
        (CloseCode.SIMULATION_FAILED, "simulation_failed: reconnect", False),
        (1006, "", False),
    ],
)
def test_refusals_end_the_drive_and_the_rest_resume_it(code, reason, refused):
    assert is_refusal(int(code), reason) is refused
