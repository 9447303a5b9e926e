"""Writing a calibrated parameter into a protocol keeps its comments and everything else."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.server.protocol.edit import ProtocolEditError, set_condition_parameter
from backend.server.protocol.loader import parse_protocol

DEMO = Path(__file__).resolve().parents[2] / "study_protocols" / "demo.yaml"


def test_only_the_parameter_changes():
    text = DEMO.read_text()
    edited = set_condition_parameter(text, 0, "c", 0.0123)
    before, after = parse_protocol(text).protocol, parse_protocol(edited).protocol
    assert after.conditions[0].parameter == 0.0123
    assert after.conditions[1:] == before.conditions[1:]
    changed = [(a, b) for a, b in zip(text.splitlines(), edited.splitlines(), strict=True) if a != b]
    assert len(changed) == 1
    assert "0.0123" in changed[0][1]
    assert [line for line in edited.splitlines() if line.startswith("#")] == [
        line for line in text.splitlines() if line.startswith("#")
    ]


def test_invalid_values_and_locations_are_refused():
    text = DEMO.read_text()
    with pytest.raises(ProtocolEditError):
        set_condition_parameter(text, 7, "c", 0.1)
    with pytest.raises(ProtocolEditError):
        set_condition_parameter(text, 0, "threshold", 0.1)
    with pytest.raises(Exception, match="p"):
        set_condition_parameter(text, 2, "p", 1.5)  # out of [0, 1]: the edited protocol does not validate
