"""Continuous-action EVOI (paper Sec. III-B) on a small synthetic actor-critic library."""

from __future__ import annotations

import numpy as np
import pytest

from backend.querying import (
    ContinuousEVOIStrategy,
    ContinuousRandomStrategy,
    ContinuousUncertaintyStrategy,
    ShapeError,
    continuous_evoi,
    evaluate_candidates,
    sample_action_pairs,
)
from backend.querying.human import preference_probability


class QuadraticLibrary:
    """Task n wants the action at its goal g_n: Q(s, a; omega_n) = s - |a - g_n|^2, actor pi_n = g_n."""

    def __init__(self, goals: np.ndarray) -> None:
        self.goals = goals
        self.action_low = np.full(goals.shape[1], -1.0)
        self.action_high = np.full(goals.shape[1], 1.0)
        self.n_hypotheses = goals.shape[0]

    def actions(self, obs: np.ndarray) -> np.ndarray:
        return self.goals.copy()

    def q(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        diff = actions[None, :, :] - self.goals[:, None, :]
        return float(obs) - (diff**2).sum(axis=2)


@pytest.fixture
def library(rng) -> QuadraticLibrary:
    return QuadraticLibrary(rng.uniform(-1, 1, size=(6, 2)))


def brute_force_evoi(library, obs, weights, beta, pair, candidate_actions):
    """EVOI (the implemented reading of Eq. 3) with explicit posteriors, one hypothesis and one candidate at a time."""
    n = len(weights)
    q_first = [library.q(obs, pair[0][None])[k, 0] for k in range(n)]
    q_second = [library.q(obs, pair[1][None])[k, 0] for k in range(n)]
    h = [float(preference_probability(q_first[k], q_second[k], beta)) for k in range(n)]
    p_first = sum(weights[k] * h[k] for k in range(n))
    q_cands = library.q(obs, candidate_actions)

    def best_value(post):
        return max(sum(post[k] * q_cands[k, c] for k in range(n)) for c in range(len(candidate_actions)))

    post_first = [weights[k] * h[k] / p_first for k in range(n)]
    post_second = [weights[k] * (1 - h[k]) / (1 - p_first) for k in range(n)]
    return p_first * best_value(post_first) + (1 - p_first) * best_value(post_second) - best_value(weights)


def test_continuous_evoi_equals_brute_force(library, rng):
    weights = rng.dirichlet(np.ones(library.n_hypotheses))
    pairs = sample_action_pairs(library.action_low, library.action_high, 7, rng)
    cands = evaluate_candidates(library, 0.3, weights, pairs)
    fast = continuous_evoi(cands, weights, beta=4.0)
    for k in range(len(pairs)):
        slow = brute_force_evoi(library, 0.3, weights, 4.0, pairs[k], cands.actions)
        assert fast[k] == pytest.approx(max(slow, 0.0), abs=1e-9)
    assert np.all(fast >= 0.0)


def test_a_pair_of_equal_actions_has_zero_evoi(library, rng):
    weights = rng.dirichlet(np.ones(library.n_hypotheses))
    action = rng.uniform(-1, 1, size=2)
    pairs = np.stack([np.stack([action, action])])
    cands = evaluate_candidates(library, 0.0, weights, pairs)
    assert continuous_evoi(cands, weights, beta=10.0)[0] == pytest.approx(0.0, abs=1e-12)


def test_sampled_candidates_are_reproducible_from_the_seed(library):
    strategy = ContinuousEVOIStrategy(c=0.0, n_pairs=20)
    weights = np.full(library.n_hypotheses, 1 / library.n_hypotheses)
    first = strategy.decide(library, 0.0, weights, 10.0, np.random.default_rng(11))
    second = strategy.decide(library, 0.0, weights, 10.0, np.random.default_rng(11))
    np.testing.assert_array_equal(first.candidates, second.candidates)
    np.testing.assert_array_equal(first.scores, second.scores)
    assert first.candidates.shape == (20, 2, 2)
    assert np.all(first.candidates >= -1.0) and np.all(first.candidates <= 1.0)


def test_evoi_strategy_asks_its_best_pair_and_acts_with_the_posterior_mean(library, rng):
    weights = rng.dirichlet(np.ones(library.n_hypotheses))
    asks = ContinuousEVOIStrategy(c=0.0, n_pairs=50).decide(library, 0.0, weights, 10.0, np.random.default_rng(2))
    assert asks.is_query
    best = int(np.argmax(asks.scores))
    np.testing.assert_array_equal(asks.pair[0], asks.candidates[best, 0])
    np.testing.assert_array_equal(asks.pair[1], asks.candidates[best, 1])
    np.testing.assert_allclose(asks.option_q, library.q(0.0, asks.candidates[best]))
    acts = ContinuousEVOIStrategy(c=1e9, n_pairs=50).decide(library, 0.0, weights, 10.0, np.random.default_rng(2))
    assert not acts.is_query
    np.testing.assert_allclose(acts.action, weights @ library.goals)


def test_uncertainty_picks_the_pair_that_most_reduces_variance(library, rng):
    weights = np.full(library.n_hypotheses, 1 / library.n_hypotheses)
    decision = ContinuousUncertaintyStrategy(threshold=0.0, n_pairs=30).decide(
        library, 0.0, weights, 10.0, np.random.default_rng(4)
    )
    assert decision.is_query
    mean_action = weights @ library.goals
    q_star = library.q(0.0, mean_action[None])[:, 0]
    prior_var = weights @ (q_star - weights @ q_star) ** 2
    assert decision.value == pytest.approx(prior_var)
    # Brute-force expected posterior variance for every candidate.
    reductions = []
    for pair in decision.candidates:
        q_pair = library.q(0.0, pair)
        h = preference_probability(q_pair[:, 0], q_pair[:, 1], 10.0)
        expected = 0.0
        for lik in (h, 1 - h):
            evidence = weights @ lik
            post = weights * lik / evidence
            expected += evidence * (post @ (q_star - post @ q_star) ** 2)
        reductions.append(prior_var - expected)
    np.testing.assert_allclose(decision.scores, reductions, rtol=1e-9, atol=1e-12)
    assert int(np.argmax(reductions)) == int(np.argmax(decision.scores))


def test_random_asks_two_random_actions_with_probability_p(library, rng):
    weights = np.full(library.n_hypotheses, 1 / library.n_hypotheses)
    strategy = ContinuousRandomStrategy(p=0.4)
    decisions = [strategy.decide(library, 0.0, weights, 10.0, rng) for _ in range(2000)]
    assert np.mean([d.is_query for d in decisions]) == pytest.approx(0.4, abs=0.04)
    queries = [d for d in decisions if d.is_query]
    assert not np.array_equal(queries[0].pair[0], queries[1].pair[0])


def test_library_of_wrong_shape_is_reported(rng):
    class Broken(QuadraticLibrary):
        def q(self, obs, actions):
            return np.zeros((1, 1))

    library = Broken(rng.uniform(-1, 1, size=(3, 2)))
    with pytest.raises(ShapeError):
        ContinuousEVOIStrategy(c=0.0, n_pairs=3).decide(library, 0.0, np.full(3, 1 / 3), 10.0, rng)
