"""Querying strategies for discrete actions: EVOI (ours), Uncertainty and Random (paper Sec. IV).

Every strategy maps the Q-values Q[N, A] of the hypotheses at the current state and the posterior weights
to a :class:`~backend.querying.decision.Decision`. When it does not ask, every strategy acts with the
paper's evaluation policy ``argmax_a E_{omega|D} Q(s, a; omega)``. Pairs already answered at the current
state (``excluded``) are never asked again; see :mod:`backend.querying.repeat`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Collection
from dataclasses import dataclass

import numpy as np

from backend.querying.decision import Decision, DecisionKind
from backend.querying.errors import ValueRangeError
from backend.querying.evoi import check_library_inputs, evoi_matrix, unordered_pairs

Pair = tuple[int, int]


def normalise_pair(a: int, b: int) -> Pair:
    """The unordered pair (a, b) written with the smaller index first."""
    return (a, b) if a <= b else (b, a)


def top_two_actions(expected_q: np.ndarray) -> Pair:
    """The best and second-best actions by expected Q (ties broken by the lower index)."""
    order = np.argsort(-expected_q, kind="stable")
    return int(order[0]), int(order[1])


class DiscreteStrategy(ABC):
    """A rule that decides, at each decision point, whether to act or which pair of actions to ask."""

    name: str

    @abstractmethod
    def decide(
        self,
        q: np.ndarray,
        weights: np.ndarray,
        beta: float,
        rng: np.random.Generator,
        excluded: Collection[Pair] = (),
    ) -> Decision:
        """Decide at one state.

        :param q: Q[N, A] of the N hypotheses at the current state.
        :param weights: posterior probabilities (N,).
        :param beta: precision of the human model the robot assumes.
        :param rng: source of randomness (only the Random baseline draws from it).
        :param excluded: unordered pairs (i < j) that may not be asked at this state.
        """

    def _act(self, expected_q: np.ndarray, value: float, scores: np.ndarray) -> Decision:
        return Decision(DecisionKind.ACT, int(np.argmax(expected_q)), None, value, scores)

    def _query(self, q: np.ndarray, expected_q: np.ndarray, pair: Pair, value: float, scores: np.ndarray) -> Decision:
        option_q = q[:, list(pair)]
        return Decision(DecisionKind.QUERY, int(np.argmax(expected_q)), pair, value, scores, option_q)

    def _top_two_query(
        self, q: np.ndarray, expected_q: np.ndarray, value: float, scores: np.ndarray, excluded: Collection[Pair]
    ) -> Decision:
        pair = normalise_pair(*top_two_actions(expected_q))
        if pair in excluded:
            return self._act(expected_q, value, scores)
        return self._query(q, expected_q, pair, value, scores)


@dataclass(frozen=True)
class EVOIStrategy(DiscreteStrategy):
    """Ours: ask the pair of highest EVOI when it exceeds the threshold ``c`` (paper Eq. 3 as its prose reads;
    :mod:`backend.querying.evoi` says why not as displayed).

    ``scores`` is the full (A, A) EVOI matrix.
    """

    c: float
    name: str = "evoi"

    def __post_init__(self) -> None:
        if not np.isfinite(self.c) or self.c < 0:
            raise ValueRangeError(f"EVOI threshold c must be finite and non-negative, got {self.c!r}")

    def decide(
        self,
        q: np.ndarray,
        weights: np.ndarray,
        beta: float,
        rng: np.random.Generator,
        excluded: Collection[Pair] = (),
    ) -> Decision:
        matrix = evoi_matrix(q, weights, beta)  # checks the inputs
        q, weights = np.asarray(q, dtype=float), np.asarray(weights, dtype=float)
        first, second = unordered_pairs(q.shape[1])
        values = matrix[first, second]
        expected_q = weights @ q
        if excluded:
            allowed = np.array([(int(i), int(j)) not in excluded for i, j in zip(first, second, strict=True)])
            values = np.where(allowed, values, -np.inf)
        best = int(np.argmax(values)) if values.size else -1
        best_value = float(values[best]) if values.size else 0.0
        if best >= 0 and best_value > self.c:
            pair = (int(first[best]), int(second[best]))
            return self._query(q, expected_q, pair, best_value, matrix)
        return self._act(expected_q, max(best_value, 0.0), matrix)


@dataclass(frozen=True)
class UncertaintyStrategy(DiscreteStrategy):
    """ThriftyDAgger-style novelty: ask the top two actions when Var_{omega|D} Q(s, a*; omega) > threshold.

    a* is the action of highest expected Q. The variance is the true posterior variance (normalised
    weights, weighted mean); the original prototype used unnormalised weights and an unweighted mean, so its
    threshold drifted as the weights decayed. ``scores`` is the posterior variance of every action's Q.
    """

    threshold: float
    name: str = "uncertainty"

    def __post_init__(self) -> None:
        if not np.isfinite(self.threshold) or self.threshold < 0:
            raise ValueRangeError(f"uncertainty threshold must be finite and non-negative, got {self.threshold!r}")

    def decide(
        self,
        q: np.ndarray,
        weights: np.ndarray,
        beta: float,
        rng: np.random.Generator,
        excluded: Collection[Pair] = (),
    ) -> Decision:
        q, weights = check_library_inputs(q, weights, beta)
        expected_q = weights @ q
        variance = weights @ (q - expected_q) ** 2
        best_action = int(np.argmax(expected_q))
        value = float(variance[best_action])
        if value > self.threshold and q.shape[1] > 1:
            return self._top_two_query(q, expected_q, value, variance, excluded)
        return self._act(expected_q, value, variance)


@dataclass(frozen=True)
class RandomStrategy(DiscreteStrategy):
    """Random baseline: with probability ``p`` ask the top two actions by expected Q.

    ``value`` is the uniform draw (a query happens when it is below ``p``); ``scores`` is the expected Q.
    """

    p: float
    name: str = "random"

    def __post_init__(self) -> None:
        if not 0.0 <= self.p <= 1.0:
            raise ValueRangeError(f"query probability p must lie in [0, 1], got {self.p!r}")

    def decide(
        self,
        q: np.ndarray,
        weights: np.ndarray,
        beta: float,
        rng: np.random.Generator,
        excluded: Collection[Pair] = (),
    ) -> Decision:
        q, weights = check_library_inputs(q, weights, beta)
        expected_q = weights @ q
        draw = float(rng.random())
        if draw < self.p and q.shape[1] > 1:
            return self._top_two_query(q, expected_q, draw, expected_q, excluded)
        return self._act(expected_q, draw, expected_q)


def make_discrete_strategy(method: str, parameter: float) -> DiscreteStrategy:
    """Build a strategy from its method name ("evoi", "uncertainty", "random") and its one parameter."""
    builders: dict[str, Callable[[float], DiscreteStrategy]] = {
        "evoi": EVOIStrategy,
        "uncertainty": UncertaintyStrategy,
        "random": RandomStrategy,
    }
    if method not in builders:
        raise ValueRangeError(f"unknown method {method!r}; expected one of {sorted(builders)}")
    return builders[method](parameter)
