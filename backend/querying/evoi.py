"""Expected value of information of a pairwise action query (paper Eq. 3, in the reading of its prose).

For a query (a1, a2) at state s, with posterior weights p over N hypotheses and Q = Q[N, A] at s::

    EVOI(a1, a2) = P(a1) * max_a E_{omega|D1} Q(s, a; omega)
                 + P(a2) * max_a E_{omega|D2} Q(s, a; omega)
                 - max_a E_{omega|D} Q(s, a; omega)

where D1 / D2 are the data plus the answer a1 / a2 and P(a_i) = E_{omega|D} H(a_i, a_other, s, omega).

**Which reading of Eq. 3 this is, and why.** The formula the paper displays (Eq. 3, and the last line of its
appendix derivation) puts the max inside the expectations over the task,
``E_{omega|D}[H(a1,a2) E_{omega'|D1} max_a Q + H(a2,a1) E_{omega'|D2} max_a Q - max_a Q(s,a;omega)]``. Read
literally it is zero for every pair and every belief: ``E_{omega|D} H(a1,a2) = P(a1)``, and by the law of
total expectation ``P(a1) E_{D1}[V] + P(a2) E_{D2}[V] = E_D[V]`` for any per-task value V, so the first two
terms average back to the third (``tests/querying/test_evoi.py`` checks this on random libraries). A
zero EVOI would never ask. Its ``max_a Q(s, a; omega')`` is also the value of knowing the task, not of
anything the robot can do after one answer. The paper's prose defines EVOI as "the expected improvement in
the expected Q value of the action taken by the robot" under the policy ``argmax_a E_{omega|D} Q``; that is
the formula above: each post-answer term is the value of the action the robot takes after that answer, the
last term the value of the action it takes now (also the form of the last term in the original
implementation). Written so, EVOI is the expected gain of acting after the answer over acting now:
non-negative by convexity of the max, zero for (a, a), and unchanged when a per-task constant is added to
a task's Q-values.

The identity ``P(a1) * E_{D1}[f] = sum_n p_n H_n(a1, a2) f_n`` removes every division, so all pairs are
computed with one matrix product over the hypotheses: ``M1 = (p * H).T @ Q`` and
``M2 = E_D[Q] - M1``.
"""

from __future__ import annotations

import numpy as np

from backend.querying.errors import ShapeError, ValueRangeError
from backend.querying.human import preference_probability

_PAIR_INDEX_CACHE: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def unordered_pairs(n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (first, second) of every unordered pair i < j of ``n_actions`` actions."""
    cached = _PAIR_INDEX_CACHE.get(n_actions)
    if cached is None:
        first, second = np.triu_indices(n_actions, k=1)
        first.flags.writeable = False
        second.flags.writeable = False
        cached = (first, second)
        _PAIR_INDEX_CACHE[n_actions] = cached
    return cached


def check_library_inputs(q: np.ndarray, weights: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Validate Q[N, K] and posterior weights (N,), returning them as float arrays."""
    q = np.asarray(q, dtype=float)
    weights = np.asarray(weights, dtype=float)
    if q.ndim != 2:
        raise ShapeError(f"q must be a 2-D array (N hypotheses, A actions), got shape {q.shape}")
    if weights.shape != (q.shape[0],):
        raise ShapeError(f"weights must have shape ({q.shape[0]},), got {weights.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueRangeError("q must be finite")
    if np.any(weights < 0) or not np.isclose(weights.sum(), 1.0, rtol=0.0, atol=1e-6):
        raise ValueRangeError("weights must be non-negative probabilities summing to 1")
    if not np.isfinite(beta) or beta < 0:
        raise ValueRangeError(f"beta must be a finite non-negative number, got {beta!r}")
    return q, weights


def evoi_of_pairs(
    q: np.ndarray,
    weights: np.ndarray,
    beta: float,
    first: np.ndarray,
    second: np.ndarray,
    q_pairs: np.ndarray | None = None,
) -> np.ndarray:
    """EVOI of each query (first[k], second[k]), vectorised over the pairs.

    :param q: Q[N, K] of every candidate action the robot could take after an answer.
    :param weights: posterior probabilities (N,).
    :param beta: precision of the human model.
    :param first: column indices into ``q_pairs`` of each pair's first option.
    :param second: column indices into ``q_pairs`` of each pair's second option.
    :param q_pairs: Q-values of the query options (N, K'), defaults to ``q`` (discrete actions, where the
        options are themselves the candidate actions).
    :returns: EVOI per pair, clipped at 0 (negative values can only be rounding error).
    """
    q_options = q if q_pairs is None else q_pairs
    h_first = preference_probability(q_options[:, first], q_options[:, second], beta)
    weighted = weights[:, None] * h_first
    expected_q = weights @ q
    after_first = weighted.T @ q
    after_second = expected_q[None, :] - after_first
    gain = after_first.max(axis=1) + after_second.max(axis=1) - expected_q.max()
    clipped: np.ndarray = np.maximum(gain, 0.0)
    return clipped


def evoi_matrix(q: np.ndarray, weights: np.ndarray, beta: float) -> np.ndarray:
    """EVOI of asking every pair of discrete actions (paper Eq. 3 as its prose reads; module docstring).

    :param q: Q-values Q[N, A] of N task hypotheses at the current state.
    :param weights: posterior probabilities (N,), summing to 1.
    :param beta: precision of the Boltzmann human model.
    :returns: symmetric (A, A) matrix; entry [i, j] is the EVOI of asking (i, j); the diagonal is 0.
    """
    q, weights = check_library_inputs(q, weights, beta)
    n_actions = q.shape[1]
    first, second = unordered_pairs(n_actions)
    values = evoi_of_pairs(q, weights, beta, first, second)
    matrix = np.zeros((n_actions, n_actions))
    matrix[first, second] = values
    matrix[second, first] = values
    return matrix


def evoi_reference(q: np.ndarray, weights: np.ndarray, beta: float, a1: int, a2: int) -> float:
    """EVOI of one query, the implemented reading (module docstring), one hypothesis at a time.

    The straightforward computation, with explicit posteriors D1 and D2 and no matrix identity: the baseline
    for ``make bench`` and the reference the vectorised path is tested against. It is not the formula the
    paper displays as Eq. 3, which is identically zero.
    """
    q, weights = check_library_inputs(q, weights, beta)
    n_hypotheses, n_actions = q.shape
    h_first = [float(preference_probability(q[n, a1], q[n, a2], beta)) for n in range(n_hypotheses)]
    p_first = sum(weights[n] * h_first[n] for n in range(n_hypotheses))
    p_second = 1.0 - p_first

    def value_after(likelihood: list[float], evidence: float) -> float:
        if evidence <= 0.0:
            return 0.0
        posterior = [weights[n] * likelihood[n] / evidence for n in range(n_hypotheses)]
        return float(max(sum(posterior[n] * q[n, a] for n in range(n_hypotheses)) for a in range(n_actions)))

    value_now = max(sum(weights[n] * q[n, a] for n in range(n_hypotheses)) for a in range(n_actions))
    value_first = value_after(h_first, p_first)
    value_second = value_after([1.0 - h for h in h_first], p_second)
    return float(p_first * value_first + p_second * value_second - value_now)
