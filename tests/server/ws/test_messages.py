"""The episode stream's message schema: committed JSON Schema current, frame headers, client message parsing."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from backend.server.ws.messages import (
    CLIENT_MESSAGE,
    FRAME_HEADER,
    PROTOCOL_VERSION,
    SCHEMA_PATH,
    AnswerMessage,
    FrameHeader,
    FrameKind,
    parse_query_id,
    query_id,
    stream_json_schema_text,
)


def test_committed_json_schema_is_current():
    assert SCHEMA_PATH.read_text(encoding="utf-8") == stream_json_schema_text(), (
        "run: python -m backend.server.ws.messages"
    )


def test_frame_header_round_trip_and_layout():
    message = FrameHeader(FrameKind.PREVIEW_RIGHT, 14, 70000, 3).pack(b"\x89PNG")
    assert FRAME_HEADER.size == 12
    assert message[:2] == bytes([PROTOCOL_VERSION, 2])
    header, image = FrameHeader.unpack(message)
    assert header == FrameHeader(FrameKind.PREVIEW_RIGHT, 14, 70000, 3)
    assert image == b"\x89PNG"
    with pytest.raises(ValueError, match="version"):
        FrameHeader.unpack(bytes([9]) + message[1:])


def test_query_ids_round_trip():
    assert parse_query_id(query_id(12, 3)) == (12, 3)


def test_client_messages_parse_strictly():
    answer = CLIENT_MESSAGE.validate_json(
        '{"type": "answer", "query_id": "q3-0", "side": "left", "shown_at_ms": 1.0, "answered_at_ms": 2.5}'
    )
    assert isinstance(answer, AnswerMessage)
    bad = [
        '{"type": "answer", "query_id": "q3-0", "side": "middle", "shown_at_ms": 1, "answered_at_ms": 2}',
        '{"type": "answer", "query_id": "3", "side": "left", "shown_at_ms": 1, "answered_at_ms": 2}',
        '{"type": "answer", "query_id": "q3-0", "side": "left", "shown_at_ms": "1", "answered_at_ms": 2}',
        '{"type": "start", "extra": 1}',
        '{"type": "shout"}',
        '{"type": "auth", "token": ""}',
        '{"type": "auth", "token": "t", "protocol_version": 1}',  # an old client is refused, not misread
    ]
    for text in bad:
        with pytest.raises(ValidationError):
            CLIENT_MESSAGE.validate_json(text)
