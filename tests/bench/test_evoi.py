"""The EVOI benchmark at tiny library sizes: one case per size, in milliseconds per decision."""

from __future__ import annotations

from backend.bench import evoi
from tests.bench.shape import written_document


def test_one_case_per_size(tmp_path):
    result = evoi.run(sizes=(4, 7))
    document = written_document(result, tmp_path)
    assert document["name"] == "evoi"
    assert [row["case"] for row in document["results"]] == ["N=4, A=5", "N=7, A=5"]
    assert {row["unit"] for row in document["results"]} == {"ms per decision"}


def test_the_reference_decision_picks_the_strategy_s_pair(rng):
    from backend.querying import EVOIStrategy

    q = rng.normal(size=(6, evoi.N_ACTIONS))
    weights = rng.dirichlet(rng.uniform(0.5, 2.0, size=6))
    decision = EVOIStrategy(c=0.0).decide(q, weights, evoi.BETA, rng)
    assert evoi.reference_decision(q, weights) == decision.pair
