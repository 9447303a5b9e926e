"""The belief: exact Bayes updates (paper Eq. 2) kept in log space."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from backend.querying import Belief, ShapeError, ValueRangeError
from tests.querying.strategies_data import finite_q


@st.composite
def answer_sequences(draw):
    n = draw(st.integers(1, 8))
    a = draw(st.integers(2, 5))
    steps = draw(st.integers(0, 12))
    qs = [draw(arrays(np.float64, (n, a), elements=finite_q)) for _ in range(steps)]
    answers = [tuple(draw(st.permutations(range(a)))[:2]) for _ in range(steps)]
    prior = draw(arrays(np.float64, (n,), elements=st.floats(0.01, 1.0)))
    beta = draw(st.floats(0.0, 20.0))
    return qs, answers, prior, beta


@given(answer_sequences())
def test_posterior_equals_closed_form_of_eq2(seq):
    qs, answers, prior, beta = seq
    belief = Belief(prior.shape[0], prior)
    for q, (chosen, other) in zip(qs, answers, strict=True):
        belief.update_discrete(q, chosen, other, beta)
    # Eq. 2: P(omega | D) proportional to P(omega) * prod_j H(chosen_j, other_j, s_j, omega).
    unnormalised = prior / prior.sum()
    for q, (chosen, other) in zip(qs, answers, strict=True):
        unnormalised = unnormalised / (1.0 + np.exp(beta * (q[:, other] - q[:, chosen])))
    np.testing.assert_allclose(belief.posterior(), unnormalised / unnormalised.sum(), rtol=1e-9, atol=1e-12)
    assert belief.posterior().sum() == pytest.approx(1.0)


def test_thousands_of_updates_do_not_underflow(rng):
    n, a = 50, 5
    belief = Belief(n)
    true_task = 7
    for _ in range(5000):
        q = rng.normal(size=(n, a))
        chosen, other = rng.choice(a, size=2, replace=False)
        if q[true_task, other] > q[true_task, chosen]:
            chosen, other = other, chosen
        belief.update_discrete(q, chosen, other, beta=10.0)
    posterior = belief.posterior()
    assert np.all(np.isfinite(posterior))
    assert posterior.sum() == pytest.approx(1.0)
    assert int(np.argmax(posterior)) == true_task
    assert np.all(np.isfinite(belief.log_weights))
    # A naive product of raw likelihoods underflows to zero long before this.
    assert belief.n_updates == 5000


def test_uniform_prior_by_default_and_reset():
    belief = Belief(4)
    np.testing.assert_allclose(belief.posterior(), np.full(4, 0.25))
    belief.update(np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(4), beta=3.0)
    assert belief.posterior()[0] > 0.25
    belief.reset()
    np.testing.assert_allclose(belief.posterior(), np.full(4, 0.25))
    assert belief.n_updates == 0


def test_given_prior_is_normalised_and_zero_prior_stays_zero():
    belief = Belief(3, np.array([2.0, 0.0, 2.0]))
    np.testing.assert_allclose(belief.posterior(), [0.5, 0.0, 0.5])
    belief.update(np.array([0.0, 5.0, 0.0]), np.zeros(3), beta=10.0)
    assert belief.posterior()[1] == 0.0


def test_copy_is_independent():
    belief = Belief(2)
    clone = belief.copy()
    clone.update(np.array([1.0, 0.0]), np.zeros(2), beta=1.0)
    np.testing.assert_allclose(belief.posterior(), [0.5, 0.5])


def test_log_weights_are_read_only():
    belief = Belief(2)
    with pytest.raises(ValueError, match="read-only"):
        belief.log_weights[0] = 1.0


@pytest.mark.parametrize(
    ("n", "prior", "error"),
    [
        (0, None, ValueRangeError),
        (2, np.array([1.0]), ShapeError),
        (2, np.array([0.0, 0.0]), ValueRangeError),
        (2, np.array([1.0, -1.0]), ValueRangeError),
    ],
)
def test_bad_priors_raise(n, prior, error):
    with pytest.raises(error):
        Belief(n, prior)


def test_update_with_wrong_shape_raises():
    with pytest.raises(ShapeError):
        Belief(3).update(np.zeros(2), np.zeros(2), beta=1.0)
