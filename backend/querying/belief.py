"""The robot's posterior over a finite library of task hypotheses (paper Eq. 2).

Weights are kept as log-weights: the original prototype multiplied raw weights and never renormalised,
so they underflowed after a few hundred answers. Here each answer adds a log-likelihood, and the log-weights
are re-centred (max subtracted) after each update, which changes nothing in the posterior but keeps the
numbers bounded for any number of updates.
"""

from __future__ import annotations

import numpy as np

from backend.querying.errors import ShapeError, ValueRangeError
from backend.querying.human import log_preference_probability


class Belief:
    """Posterior over N task hypotheses, stored as log-weights.

    :param n_hypotheses: number of task hypotheses N in the library.
    :param prior: optional prior probabilities (N,), non-negative, summing to a positive number; uniform if
        omitted (the paper's choice when the task prior is unknown).
    """

    def __init__(self, n_hypotheses: int, prior: np.ndarray | None = None) -> None:
        if n_hypotheses < 1:
            raise ValueRangeError(f"a belief needs at least one hypothesis, got {n_hypotheses}")
        if prior is None:
            self._log_prior = np.zeros(n_hypotheses)
        else:
            prior = np.asarray(prior, dtype=float)
            if prior.shape != (n_hypotheses,):
                raise ShapeError(f"prior must have shape ({n_hypotheses},), got {prior.shape}")
            if not np.all(np.isfinite(prior)) or np.any(prior < 0) or prior.sum() <= 0:
                raise ValueRangeError("prior must be finite, non-negative and not all zero")
            with np.errstate(divide="ignore"):
                self._log_prior = np.log(prior / prior.sum())
        self._log_weights = self._log_prior.copy()
        self.n_updates = 0

    @property
    def n_hypotheses(self) -> int:
        """Number of task hypotheses N."""
        return self._log_weights.shape[0]

    @property
    def log_weights(self) -> np.ndarray:
        """Unnormalised log-weights (a read-only view), max re-centred to 0."""
        view = self._log_weights.view()
        view.flags.writeable = False
        return view

    def posterior(self) -> np.ndarray:
        """Posterior probabilities (N,), summing to 1."""
        shifted = np.exp(self._log_weights - self._log_weights.max())
        posterior: np.ndarray = shifted / shifted.sum()
        return posterior

    def update(self, q_chosen: np.ndarray, q_other: np.ndarray, beta: float) -> None:
        """Bayes update with one answer: the person chose the option whose Q-values are ``q_chosen``.

        :param q_chosen: Q-values of the chosen option under every hypothesis (N,).
        :param q_other: Q-values of the rejected option under every hypothesis (N,).
        :param beta: precision of the Boltzmann human model.
        """
        q_chosen = np.asarray(q_chosen, dtype=float)
        q_other = np.asarray(q_other, dtype=float)
        if q_chosen.shape != (self.n_hypotheses,) or q_other.shape != (self.n_hypotheses,):
            raise ShapeError(
                f"Q-values must have shape ({self.n_hypotheses},), got {q_chosen.shape} and {q_other.shape}"
            )
        self._log_weights = self._log_weights + log_preference_probability(q_chosen, q_other, beta)
        self._log_weights -= self._log_weights.max()
        self.n_updates += 1

    def update_discrete(self, q: np.ndarray, chosen: int, other: int, beta: float) -> None:
        """Bayes update for a discrete query: ``q`` is Q[N, A] at the query's state."""
        q = np.asarray(q, dtype=float)
        self.update(q[:, chosen], q[:, other], beta)

    def reset(self) -> None:
        """Forget every answer: return to the prior."""
        self._log_weights = self._log_prior.copy()
        self.n_updates = 0

    def copy(self) -> Belief:
        """An independent copy (for what-if computations and replay checks)."""
        clone = Belief.__new__(Belief)
        clone._log_prior = self._log_prior.copy()
        clone._log_weights = self._log_weights.copy()
        clone.n_updates = self.n_updates
        return clone
