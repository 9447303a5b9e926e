"""The discrete strategies: EVOI (ours), Uncertainty and Random."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from backend.querying import (
    DecisionKind,
    EVOIStrategy,
    RandomStrategy,
    UncertaintyStrategy,
    ValueRangeError,
    evoi_matrix,
    make_discrete_strategy,
)
from tests.querying.strategies_data import libraries

DISAGREE = np.array([[1.0, 0.0, 0.4], [0.0, 1.0, 0.4]])
HALF = np.array([0.5, 0.5])


@given(libraries())
def test_evoi_strategy_asks_the_argmax_pair_exactly_when_it_beats_c(lib):
    q, weights, beta = lib
    matrix = evoi_matrix(q, weights, beta)
    best = matrix.max()
    for c in (0.0, best / 2, best, best * 2 + 1e-3):
        decision = EVOIStrategy(c).decide(q, weights, beta, np.random.default_rng(0))
        np.testing.assert_array_equal(decision.scores, matrix)  # the strategy's EVOI is evoi_matrix's, bit for bit
        assert decision.value == best
        if best > c:
            assert decision.kind is DecisionKind.QUERY
            assert matrix[decision.pair] == best
            np.testing.assert_array_equal(decision.option_q, q[:, list(decision.pair)])
        else:
            assert decision.kind is DecisionKind.ACT
            assert decision.pair is None
        assert decision.action == int(np.argmax(weights @ q))


def test_evoi_strategy_skips_excluded_pairs():
    strategy = EVOIStrategy(0.0)
    first = strategy.decide(DISAGREE, HALF, 5.0, np.random.default_rng(0))
    assert first.pair == (0, 1)
    second = strategy.decide(DISAGREE, HALF, 5.0, np.random.default_rng(0), excluded={(0, 1)})
    assert second.is_query
    assert second.pair != (0, 1)
    everything = {(0, 1), (0, 2), (1, 2)}
    assert not strategy.decide(DISAGREE, HALF, 5.0, np.random.default_rng(0), excluded=everything).is_query


def test_uncertainty_uses_true_posterior_variance_of_the_best_action():
    q = np.array([[1.0, 0.0], [0.0, 0.9], [0.5, 0.2]])
    weights = np.array([0.5, 0.25, 0.25])
    expected = weights @ q
    best = int(np.argmax(expected))
    variance = float(weights @ (q[:, best] - expected[best]) ** 2)
    asks = UncertaintyStrategy(variance * 0.99).decide(q, weights, 10.0, np.random.default_rng(0))
    acts = UncertaintyStrategy(variance * 1.01).decide(q, weights, 10.0, np.random.default_rng(0))
    assert asks.is_query and asks.value == pytest.approx(variance)
    assert asks.pair == (0, 1)
    assert not acts.is_query
    np.testing.assert_allclose(asks.scores, weights @ (q - expected) ** 2)


def test_uncertainty_asks_the_top_two_by_expected_q():
    q = np.array([[0.1, 0.9, 0.5, 0.8], [0.3, 0.1, 0.6, 0.7]])
    decision = UncertaintyStrategy(0.0).decide(q, HALF, 10.0, np.random.default_rng(0))
    # Expected Q is [0.2, 0.5, 0.55, 0.75]: the top two are actions 3 and 2.
    assert decision.pair == (2, 3)


def test_random_asks_with_probability_p(rng):
    strategy = RandomStrategy(0.3)
    decisions = [strategy.decide(DISAGREE, HALF, 10.0, rng) for _ in range(5000)]
    rate = np.mean([d.is_query for d in decisions])
    assert rate == pytest.approx(0.3, abs=0.02)
    assert {d.pair for d in decisions if d.is_query} == {(0, 1)}


def test_random_is_reproducible_from_the_seed():
    strategy = RandomStrategy(0.5)
    runs = [
        [strategy.decide(DISAGREE, HALF, 10.0, g).is_query for _ in range(50)]
        for g in (np.random.default_rng(3), np.random.default_rng(3))
    ]
    assert runs[0] == runs[1]


def test_top_two_query_that_was_already_asked_becomes_an_act():
    decision = RandomStrategy(1.0).decide(DISAGREE, HALF, 10.0, np.random.default_rng(0), excluded={(0, 1)})
    assert not decision.is_query


@pytest.mark.parametrize(("method", "param"), [("evoi", -1.0), ("uncertainty", -0.1), ("random", 1.5), ("nope", 0.1)])
def test_bad_parameters_are_refused(method, param):
    with pytest.raises(ValueRangeError):
        make_discrete_strategy(method, param)
