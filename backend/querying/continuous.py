"""Querying with continuous actions (paper Sec. III-B): sampled candidate pairs and task actors.

With a continuous action space neither "all pairs" nor ``max_a Q`` can be enumerated. Following the paper:

- M candidate queries are sampled uniformly from the action box (``rng``), and the best one is asked if
  its EVOI exceeds ``c``;
- each task's maximiser of Q is given by its actor, ``max_a Q(s, a; omega) = Q(s, pi(s; omega); omega)``;
- when not asking, the robot acts with the posterior mean of the actors' actions,
  ``sum_n p_n pi(s; omega_n)``.

The post-answer value ``max_a E_{omega|D_i} Q(s, a; omega)`` is taken over a finite candidate set: every
task actor's action (where the maximisers lie), the current posterior-mean action, and the sampled query
options. On that set the discrete identities hold exactly, so continuous EVOI is non-negative and zero
for a pair of equal actions, and one batched critic call ``Q(s, C; omega_n)`` for every hypothesis and
candidate serves the whole decision.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from backend.querying.decision import Decision, DecisionKind
from backend.querying.errors import ShapeError, ValueRangeError
from backend.querying.evoi import check_library_inputs, evoi_of_pairs
from backend.querying.human import preference_probability

ObsT = TypeVar("ObsT")
ObsT_contra = TypeVar("ObsT_contra", contravariant=True)


class ActorCriticLibrary(Protocol[ObsT_contra]):
    """A library of N task-conditioned actor-critics for one continuous control problem.

    ``action_low`` and ``action_high`` bound the action box (d,). The observation type is the library's own
    (an array, or a goal env's dict): the querying core passes it through without reading it.
    """

    action_low: np.ndarray
    action_high: np.ndarray

    def actions(self, obs: ObsT_contra) -> np.ndarray:
        """Each task's actor action pi(s; omega_n), shape (N, d)."""
        ...

    def q(self, obs: ObsT_contra, actions: np.ndarray) -> np.ndarray:
        """Q(s, a_k; omega_n) for every hypothesis n and every action a_k of ``actions`` (K, d): shape (N, K)."""
        ...


@dataclass(frozen=True)
class CandidateValues:
    """The candidate actions of one continuous decision and their Q under every hypothesis.

    Columns of ``q``: the N actor actions, then the posterior-mean action, then the 2M query options
    (pair k is columns ``pair_offset + 2k`` and ``pair_offset + 2k + 1``).
    """

    actions: np.ndarray
    q: np.ndarray
    mean_action: np.ndarray
    pairs: np.ndarray

    @property
    def mean_column(self) -> int:
        """Column of the posterior-mean action in ``q``."""
        return int(self.q.shape[0])

    @property
    def pair_offset(self) -> int:
        """Column of the first option of the first sampled pair in ``q``."""
        return int(self.q.shape[0]) + 1


def sample_action_pairs(low: np.ndarray, high: np.ndarray, n_pairs: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``n_pairs`` query candidates uniformly from the action box: shape (M, 2, d)."""
    low = np.asarray(low, dtype=float)
    high = np.asarray(high, dtype=float)
    if low.shape != high.shape or low.ndim != 1 or np.any(high < low):
        raise ShapeError("action bounds must be two 1-D arrays of equal shape with low <= high")
    if n_pairs < 1:
        raise ValueRangeError(f"the number of sampled pairs must be at least 1, got {n_pairs}")
    return rng.uniform(low, high, size=(n_pairs, 2, low.shape[0]))


def evaluate_candidates(
    library: ActorCriticLibrary[ObsT], obs: ObsT, weights: np.ndarray, pairs: np.ndarray
) -> CandidateValues:
    """One batched critic call for the actors' actions, the posterior-mean action and the sampled options."""
    actor_actions = np.asarray(library.actions(obs), dtype=float)
    if actor_actions.ndim != 2 or actor_actions.shape[0] != weights.shape[0]:
        raise ShapeError(f"library.actions must return (N, d) with N = {weights.shape[0]}, got {actor_actions.shape}")
    mean_action = weights @ actor_actions
    options = pairs.reshape(-1, actor_actions.shape[1])
    actions = np.concatenate([actor_actions, mean_action[None, :], options], axis=0)
    q = np.asarray(library.q(obs, actions), dtype=float)
    if q.shape != (weights.shape[0], actions.shape[0]):
        raise ShapeError(f"library.q must return (N, K) = {(weights.shape[0], actions.shape[0])}, got {q.shape}")
    return CandidateValues(actions=actions, q=q, mean_action=mean_action, pairs=pairs)


def continuous_evoi(candidates: CandidateValues, weights: np.ndarray, beta: float) -> np.ndarray:
    """EVOI of every sampled pair (M,), with the max over the candidate set (module docstring)."""
    q, weights = check_library_inputs(candidates.q, weights, beta)
    n_pairs = candidates.pairs.shape[0]
    first = candidates.pair_offset + 2 * np.arange(n_pairs)
    return evoi_of_pairs(q, weights, beta, first, first + 1)


class ContinuousStrategy(ABC):
    """A querying rule for continuous actions; acts with the posterior-mean action when not asking."""

    name: str
    n_pairs: int

    @abstractmethod
    def decide(
        self, library: ActorCriticLibrary[ObsT], obs: ObsT, weights: np.ndarray, beta: float, rng: np.random.Generator
    ) -> Decision:
        """Decide at one state: act with a vector action, or ask two vector actions."""

    def _sample(self, library: ActorCriticLibrary[Any], rng: np.random.Generator) -> np.ndarray:
        return sample_action_pairs(library.action_low, library.action_high, self.n_pairs, rng)

    @staticmethod
    def _query(cands: CandidateValues, index: int, value: float, scores: np.ndarray) -> Decision:
        column = cands.pair_offset + 2 * index
        pair = (cands.pairs[index, 0].copy(), cands.pairs[index, 1].copy())
        option_q = cands.q[:, column : column + 2].copy()
        return Decision(DecisionKind.QUERY, cands.mean_action, pair, value, scores, option_q, cands.pairs)

    @staticmethod
    def _act(cands: CandidateValues, value: float, scores: np.ndarray) -> Decision:
        return Decision(DecisionKind.ACT, cands.mean_action, None, value, scores, None, cands.pairs)


@dataclass(frozen=True)
class ContinuousEVOIStrategy(ContinuousStrategy):
    """Ours, continuous: ask the sampled pair of highest EVOI when it exceeds ``c`` (M = ``n_pairs``)."""

    c: float
    n_pairs: int = 200
    name: str = "evoi"

    def decide(
        self, library: ActorCriticLibrary[ObsT], obs: ObsT, weights: np.ndarray, beta: float, rng: np.random.Generator
    ) -> Decision:
        cands = evaluate_candidates(library, obs, weights, self._sample(library, rng))
        scores = continuous_evoi(cands, weights, beta)
        best = int(np.argmax(scores))
        if scores[best] > self.c:
            return self._query(cands, best, float(scores[best]), scores)
        return self._act(cands, float(scores[best]), scores)


@dataclass(frozen=True)
class ContinuousUncertaintyStrategy(ContinuousStrategy):
    """Uncertainty, continuous: when Var_{omega|D} Q(s, a*; omega) exceeds the threshold (a* the action
    the robot would take), ask the sampled pair whose answer most reduces that variance in expectation.

    ``scores`` is each sampled pair's expected variance reduction.
    """

    threshold: float
    n_pairs: int = 200
    name: str = "uncertainty"

    def decide(
        self, library: ActorCriticLibrary[ObsT], obs: ObsT, weights: np.ndarray, beta: float, rng: np.random.Generator
    ) -> Decision:
        cands = evaluate_candidates(library, obs, weights, self._sample(library, rng))
        q_star = cands.q[:, cands.mean_column]
        mean = weights @ q_star
        variance = float(weights @ (q_star - mean) ** 2)
        scores = expected_variance_reduction(cands, weights, beta, q_star, variance)
        if variance > self.threshold:
            return self._query(cands, int(np.argmax(scores)), variance, scores)
        return self._act(cands, variance, scores)


def expected_variance_reduction(
    cands: CandidateValues, weights: np.ndarray, beta: float, values: np.ndarray, variance: float
) -> np.ndarray:
    """Prior variance of ``values`` minus its expected posterior variance after each sampled pair's answer."""
    n_pairs = cands.pairs.shape[0]
    first = cands.pair_offset + 2 * np.arange(n_pairs)
    h_first = preference_probability(cands.q[:, first], cands.q[:, first + 1], beta)
    total_first = weights @ values
    total_second = weights @ values**2
    w_first = weights[:, None] * h_first
    p_first = w_first.sum(axis=0)
    m1_first = values @ w_first
    m2_first = (values**2) @ w_first
    m1_second = total_first - m1_first
    m2_second = total_second - m2_first
    p_second = 1.0 - p_first
    with np.errstate(divide="ignore", invalid="ignore"):
        var_first = np.where(p_first > 0, m2_first - m1_first**2 / p_first, 0.0)
        var_second = np.where(p_second > 0, m2_second - m1_second**2 / p_second, 0.0)
    return variance - (var_first + var_second)


@dataclass(frozen=True)
class ContinuousRandomStrategy(ContinuousStrategy):
    """Random, continuous: with probability ``p`` ask two uniformly random actions."""

    p: float
    n_pairs: int = 1
    name: str = "random"

    def decide(
        self, library: ActorCriticLibrary[ObsT], obs: ObsT, weights: np.ndarray, beta: float, rng: np.random.Generator
    ) -> Decision:
        draw = float(rng.random())
        cands = evaluate_candidates(library, obs, weights, self._sample(library, rng))
        scores = np.array([draw])
        if draw < self.p:
            return self._query(cands, 0, draw, scores)
        return self._act(cands, draw, scores)
