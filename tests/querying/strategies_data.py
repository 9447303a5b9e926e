"""Hypothesis strategies for Q-libraries and posteriors shared by the querying tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

finite_q = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False, allow_infinity=False)


@st.composite
def libraries(draw, max_hypotheses: int = 12, max_actions: int = 6):
    """(Q[N, A], posterior weights (N,), beta) with N >= 1, A >= 2."""
    n = draw(st.integers(1, max_hypotheses))
    a = draw(st.integers(2, max_actions))
    q = draw(arrays(np.float64, (n, a), elements=finite_q))
    raw = draw(arrays(np.float64, (n,), elements=st.floats(0.0, 1.0, allow_nan=False)))
    raw = raw + 1e-3
    weights = raw / raw.sum()
    beta = draw(st.floats(0.0, 50.0, allow_nan=False))
    return q, weights, beta
