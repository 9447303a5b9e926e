"""The sessions benchmark with a one-rung ladder and a short drive: two real servers, one session each."""

from __future__ import annotations

import pytest

from backend.bench import sessions
from tests.bench.shape import written_document

pytestmark = pytest.mark.slow


def test_a_one_rung_ladder_reports_held_sessions_and_the_gap(tmp_path):
    document = written_document(sessions.run(ladder=(1,), episode_s=2), tmp_path)
    assert document["name"] == "sessions"
    held, *gaps = document["results"]
    assert held["case"] == f"real-time sessions held (p95 frame gap < {sessions.GAP_LIMIT_MS:g} ms, 2 s episodes)"
    assert held["unit"] == "sessions"
    assert held["ours"] in (0, 1) and held["baseline"] in (0, 1)
    assert held["ratio"] == (held["ours"] / held["baseline"] if held["baseline"] else float("inf"))
    assert [row["case"] for row in gaps] == ["p95 frame gap, 1 sessions"]
    assert gaps[0]["unit"] == "ms"


def test_the_protocol_is_a_valid_study_with_the_asked_duration(tmp_path):
    from backend.server.protocol.loader import load_protocol

    path = tmp_path / "bench.yaml"
    path.write_text(sessions.protocol_text(2.5))
    assert load_protocol(path).protocol.episodes.duration_s == 2.5
