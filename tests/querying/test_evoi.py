"""Properties of the EVOI matrix (paper Eq. 3 in the reading of its prose), its agreement with the per-pair
reference, and why the formula the paper displays cannot be the one implemented: it is zero for every pair."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from backend.querying import ShapeError, ValueRangeError, evoi_matrix, evoi_reference
from backend.querying.human import preference_probability
from tests.querying.strategies_data import finite_q, libraries


@given(libraries())
def test_evoi_is_non_negative(lib):
    q, weights, beta = lib
    assert np.all(evoi_matrix(q, weights, beta) >= 0.0)


@given(libraries())
def test_evoi_of_a_pair_with_itself_is_zero_and_matrix_is_symmetric(lib):
    q, weights, beta = lib
    matrix = evoi_matrix(q, weights, beta)
    assert np.array_equal(np.diag(matrix), np.zeros(q.shape[1]))
    assert np.array_equal(matrix, matrix.T)
    for a in range(q.shape[1]):
        assert evoi_reference(q, weights, beta, a, a) == pytest.approx(0.0, abs=1e-12)


@given(libraries(), st.data())
def test_per_task_constant_leaves_evoi_unchanged(lib, data):
    q, weights, beta = lib
    shift = data.draw(arrays(np.float64, (q.shape[0],), elements=finite_q))
    shifted = evoi_matrix(q + shift[:, None], weights, beta)
    np.testing.assert_allclose(shifted, evoi_matrix(q, weights, beta), rtol=0, atol=1e-9)


@settings(max_examples=200)
@given(libraries())
def test_matrix_equals_brute_force_enumeration(lib):
    q, weights, beta = lib
    matrix = evoi_matrix(q, weights, beta)
    for i in range(q.shape[1]):
        for j in range(q.shape[1]):
            if i != j:
                assert matrix[i, j] == pytest.approx(max(evoi_reference(q, weights, beta, i, j), 0.0), abs=1e-9)


def test_hand_computed_two_hypothesis_example():
    # Two tasks disagree on the best of two actions; with a perfectly informative answer (beta large)
    # the robot learns the task and gains the expected regret of acting now.
    q = np.array([[1.0, 0.0], [0.0, 1.0]])
    weights = np.array([0.7, 0.3])
    # Acting now takes action 0: value 0.7. After a perfect answer: value 1. EVOI -> 0.3.
    assert evoi_matrix(q, weights, beta=1e4)[0, 1] == pytest.approx(0.3, abs=1e-12)
    # With beta = 0 the answer carries no information.
    assert evoi_matrix(q, weights, beta=0.0)[0, 1] == pytest.approx(0.0, abs=1e-15)


def test_informative_pair_beats_uninformative_pair():
    # Actions 0 and 1 separate the tasks; action 2 is equally good under both, so (0, 2) teaches less.
    q = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])
    matrix = evoi_matrix(q, np.array([0.5, 0.5]), beta=5.0)
    assert matrix[0, 1] > matrix[0, 2] > 0.0


def test_single_hypothesis_has_no_value_of_information(rng):
    q = rng.normal(size=(1, 4))
    assert np.array_equal(evoi_matrix(q, np.array([1.0]), beta=10.0), np.zeros((4, 4)))


@pytest.mark.parametrize(
    ("q", "weights", "beta", "error"),
    [
        (np.zeros(3), np.ones(3) / 3, 1.0, ShapeError),
        (np.zeros((3, 2)), np.ones(2) / 2, 1.0, ShapeError),
        (np.zeros((2, 2)), np.array([0.5, 0.6]), 1.0, ValueRangeError),
        (np.zeros((2, 2)), np.array([1.5, -0.5]), 1.0, ValueRangeError),
        (np.array([[np.nan, 0.0]]), np.array([1.0]), 1.0, ValueRangeError),
        (np.zeros((2, 2)), np.ones(2) / 2, -1.0, ValueRangeError),
    ],
)
def test_bad_inputs_raise_clear_errors(q, weights, beta, error):
    with pytest.raises(error):
        evoi_matrix(q, weights, beta)


def eq3_as_displayed(q: np.ndarray, weights: np.ndarray, beta: float, a1: int, a2: int) -> float:
    """The paper's displayed Eq. 3, term by term, one hypothesis at a time:

    E_{omega|D}[ H(a1, a2, s, omega) E_{omega'|D1} max_a Q(s, a; omega')
               + H(a2, a1, s, omega) E_{omega'|D2} max_a Q(s, a; omega') - max_a Q(s, a; omega) ].
    """
    n = q.shape[0]
    h_first = [float(preference_probability(q[k, a1], q[k, a2], beta)) for k in range(n)]
    value = [max(q[k]) for k in range(n)]
    evidence_first = sum(weights[k] * h_first[k] for k in range(n))
    evidence_second = sum(weights[k] * (1.0 - h_first[k]) for k in range(n))
    value_after_first = sum(weights[k] * h_first[k] * value[k] for k in range(n)) / evidence_first
    value_after_second = sum(weights[k] * (1.0 - h_first[k]) * value[k] for k in range(n)) / evidence_second
    return sum(
        weights[k] * (h_first[k] * value_after_first + (1.0 - h_first[k]) * value_after_second - value[k])
        for k in range(n)
    )


@settings(max_examples=300)
@given(libraries(), st.data())
def test_the_displayed_eq3_is_zero_for_every_pair(lib, data):
    # Why evoi_matrix implements the prose's reading: the displayed formula averages the post-answer
    # E_{omega'} max_a Q back to the prior's E_omega max_a Q (law of total expectation), whatever Q, belief,
    # beta and pair. The beta range keeps both answers' evidence away from 0 (no division by zero).
    q, weights, _ = lib
    beta = data.draw(st.floats(0.0, 5.0, allow_nan=False))
    a1, a2 = data.draw(st.integers(0, q.shape[1] - 1)), data.draw(st.integers(0, q.shape[1] - 1))
    assert eq3_as_displayed(q, weights, beta, a1, a2) == pytest.approx(0.0, abs=1e-9)


def test_the_displayed_eq3_is_zero_where_the_implemented_evoi_is_not():
    # The hand-computed example above: acting now is worth 0.7, after a near-perfect answer 1, EVOI 0.3;
    # the displayed formula gives 0.7 * 1 + 0.3 * 1 - 1 = 0.
    q = np.array([[1.0, 0.0], [0.0, 1.0]])
    weights = np.array([0.7, 0.3])
    assert eq3_as_displayed(q, weights, 20.0, 0, 1) == pytest.approx(0.0, abs=1e-12)
    assert evoi_reference(q, weights, 20.0, 0, 1) == pytest.approx(0.3, abs=1e-6)
    assert evoi_matrix(q, weights, 20.0)[0, 1] == pytest.approx(evoi_reference(q, weights, 20.0, 0, 1), abs=1e-12)
