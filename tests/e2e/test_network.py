"""The network bench end to end on a short drive: a real server behind the shaping proxy with the poor
profile, Chromium driving once with frames drawn on arrival and once from the playout buffer, and the JSON
document with both sides of every case (no timing is asserted)."""

from __future__ import annotations

import pytest

from backend.bench import network
from backend.server.protocol.loader import load_protocol
from tests.bench.shape import written_document

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def test_the_bench_protocol_is_a_valid_study(tmp_path):
    path = tmp_path / "netbench.yaml"
    path.write_text(network.protocol_text(6, 0.8))
    loaded = load_protocol(path).protocol
    assert loaded.episodes.duration_s == 6
    assert loaded.conditions[0].p == 0.8


def test_the_network_bench_measures_both_playouts_under_the_poor_profile(tmp_path, capsys):
    result = network.run(profiles=("poor",), episode_s=6, query_p=0.8)
    document = written_document(result, tmp_path)
    assert document["name"] == "network"
    label = "poor (250 +- 80 ms, 1% stalls, 1 Mbit/s)"
    assert [row["case"] for row in document["results"]] == [
        f"p95 displayed-frame gap, {label}",
        f"median query-to-previews, {label}",
        f"median answer-to-ack, {label}",
    ]
    assert {row["unit"] for row in document["results"]} == {"ms"}
    printed = capsys.readouterr().out
    assert "poor (250 +- 80 ms, 1% stalls, 1 Mbit/s), arrival:" in printed
    assert "poor (250 +- 80 ms, 1% stalls, 1 Mbit/s), buffer:" in printed
