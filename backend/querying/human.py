"""The Boltzmann-rational human response model (paper Eq. 1).

``H(a1, a2, s, omega) = 1 / (1 + exp(beta * (Q(s, a2; omega) - Q(s, a1; omega))))`` is the probability
that a person whose task is ``omega`` prefers ``a1`` over ``a2``. It is computed here with ``tanh`` so
that it never overflows, and its logarithm with ``logaddexp`` so that thousands of belief updates keep
full precision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from backend.querying.errors import ValueRangeError


def preference_probability(q_first: npt.ArrayLike, q_second: npt.ArrayLike, beta: float) -> np.ndarray:
    """Probability that the first option is preferred, elementwise over hypotheses (Eq. 1)."""
    diff = np.asarray(q_first, dtype=float) - np.asarray(q_second, dtype=float)
    probability: np.ndarray = 0.5 * (1.0 + np.tanh(0.5 * beta * diff))
    return probability


def log_preference_probability(q_chosen: npt.ArrayLike, q_other: npt.ArrayLike, beta: float) -> np.ndarray:
    """``log H(chosen, other)`` without underflow: ``-log(1 + exp(-beta * (Q_chosen - Q_other)))``."""
    diff = np.asarray(q_chosen, dtype=float) - np.asarray(q_other, dtype=float)
    log_probability: np.ndarray = -np.logaddexp(0.0, -beta * diff)
    return log_probability


class SimulatedExpert(Protocol):
    """Anything that answers a pairwise query from the true task's Q-values of the two options."""

    def prefers_first(self, q_first: float, q_second: float, rng: np.random.Generator) -> bool: ...

    def answer(self, q_true: np.ndarray, pair: tuple[int, int], rng: np.random.Generator) -> int: ...


@dataclass(frozen=True)
class BoltzmannHuman:
    """A person who answers pairwise action queries noisily-rationally with precision ``beta``.

    Used both as the robot's model of the person (inside the belief update and EVOI) and as the
    simulated expert that answers queries from a known task's Q-values.
    """

    beta: float

    def __post_init__(self) -> None:
        if not np.isfinite(self.beta) or self.beta < 0:
            raise ValueRangeError(f"beta must be a finite non-negative number, got {self.beta!r}")

    def probability_first(self, q_first: npt.ArrayLike, q_second: npt.ArrayLike) -> np.ndarray:
        """Probability of preferring the first option, per hypothesis."""
        return preference_probability(q_first, q_second, self.beta)

    def log_likelihood(self, q_chosen: npt.ArrayLike, q_other: npt.ArrayLike) -> np.ndarray:
        """Log-likelihood of the observed choice, per hypothesis."""
        return log_preference_probability(q_chosen, q_other, self.beta)

    def prefers_first(self, q_first: float, q_second: float, rng: np.random.Generator) -> bool:
        """Sample whether the person prefers the first option, given its and the other's true Q."""
        return bool(rng.random() < float(self.probability_first(q_first, q_second)))

    def answer(self, q_true: np.ndarray, pair: tuple[int, int], rng: np.random.Generator) -> int:
        """Sample the chosen action of ``pair`` for a person whose Q-values over actions are ``q_true``."""
        first, second = pair
        return first if self.prefers_first(q_true[first], q_true[second], rng) else second


@dataclass(frozen=True)
class ArgmaxHuman:
    """A noise-free expert: always picks the option with the higher true Q-value (ties at random)."""

    def prefers_first(self, q_first: float, q_second: float, rng: np.random.Generator) -> bool:
        """Whether the first option has the higher true Q; a fair coin decides exact ties."""
        if q_first != q_second:
            return bool(q_first > q_second)
        return bool(rng.random() < 0.5)

    def answer(self, q_true: np.ndarray, pair: tuple[int, int], rng: np.random.Generator) -> int:
        """Return the better action of ``pair`` under ``q_true``."""
        first, second = pair
        return first if self.prefers_first(q_true[first], q_true[second], rng) else second
