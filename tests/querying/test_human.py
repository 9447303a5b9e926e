"""The Boltzmann human model (paper Eq. 1) and the argmax expert."""

from __future__ import annotations

import numpy as np
import pytest

from backend.querying import ArgmaxHuman, BoltzmannHuman, ValueRangeError
from backend.querying.human import log_preference_probability, preference_probability


def test_probability_matches_eq1_and_is_stable_for_extremes():
    q1, q2, beta = np.array([1.0, 0.2]), np.array([0.5, 0.9]), 3.0
    expected = 1.0 / (1.0 + np.exp(beta * (q2 - q1)))
    np.testing.assert_allclose(preference_probability(q1, q2, beta), expected, rtol=1e-12)
    with np.errstate(over="raise"):
        assert preference_probability(1e6, 0.0, 10.0) == 1.0
        assert preference_probability(0.0, 1e6, 10.0) == 0.0
        assert np.isfinite(log_preference_probability(0.0, 1e6, 10.0))
        assert log_preference_probability(0.0, 1e6, 10.0) == pytest.approx(-1e7)


def test_probabilities_of_both_answers_sum_to_one(rng):
    q = rng.normal(size=(2, 100))
    total = preference_probability(q[0], q[1], 4.0) + preference_probability(q[1], q[0], 4.0)
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-15)


def test_boltzmann_answers_match_their_probability(rng):
    human = BoltzmannHuman(beta=2.0)
    q_true = np.array([0.0, 0.5])
    answers = [human.answer(q_true, (0, 1), rng) for _ in range(20000)]
    frequency_second = np.mean(np.array(answers) == 1)
    expected = 1.0 / (1.0 + np.exp(-2.0 * 0.5))
    assert frequency_second == pytest.approx(expected, abs=0.01)


def test_boltzmann_sampling_is_reproducible_from_the_seed():
    human = BoltzmannHuman(beta=1.0)
    q_true = np.array([0.1, 0.2, 0.3])
    first = [human.answer(q_true, (0, 2), np.random.default_rng(5)) for _ in range(3)]
    second = [human.answer(q_true, (0, 2), np.random.default_rng(5)) for _ in range(3)]
    assert first == second


def test_argmax_expert_picks_the_better_option_and_breaks_ties_fairly(rng):
    expert = ArgmaxHuman()
    assert expert.answer(np.array([0.0, 1.0]), (0, 1), rng) == 1
    assert expert.answer(np.array([2.0, 1.0]), (1, 0), rng) == 0
    ties = [expert.answer(np.array([1.0, 1.0]), (0, 1), rng) for _ in range(4000)]
    assert np.mean(ties) == pytest.approx(0.5, abs=0.03)


@pytest.mark.parametrize("beta", [-1.0, float("nan"), float("inf")])
def test_invalid_beta_is_refused(beta):
    with pytest.raises(ValueRangeError):
        BoltzmannHuman(beta)
