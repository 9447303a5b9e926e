"""The online agent: a Q-library, a belief over its hypotheses and a querying strategy.

One decision point (one state) goes::

    agent.observe(obs)                 # new state: Q[N, A] computed once, answered pairs forgotten
    decision = agent.decide(rng)       # act, or ask a pair
    while decision.is_query:
        chosen = ...                   # 0 if the person prefers decision.pair[0], 1 otherwise
        agent.learn(decision, chosen)  # exact Bayes update (Eq. 2)
        decision = agent.decide(rng)   # decide again at the same state (it may ask again)
    env.step(decision.action)

The same agent drives the simulations (with a simulated expert) and the study server (with a person).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from backend.querying import (
    ActorCriticLibrary,
    Belief,
    ContinuousStrategy,
    Decision,
    DecisionKind,
    DiscreteStrategy,
    RepeatRule,
    ValueRangeError,
)
from backend.querying.strategies import normalise_pair


class HypothesisLibrary(Protocol):
    """Q-values of a fixed set of N task hypotheses over A discrete actions."""

    @property
    def n_hypotheses(self) -> int:
        """Number of task hypotheses N."""
        ...

    def q_values(self, obs: Any) -> np.ndarray:
        """Q[N, A] of every hypothesis at observation ``obs``, in one batched call."""
        ...


class AgentStateError(RuntimeError):
    """The agent was used out of order (decide before observe, learn without an open query)."""


class OnlineAgent:
    """Acts in an environment and asks a person pairwise action queries when its strategy says so.

    :param library: a :class:`HypothesisLibrary` (discrete actions) or an
        :class:`~backend.querying.ActorCriticLibrary` (continuous actions), matching ``strategy``.
    :param strategy: the querying rule (EVOI, Uncertainty or Random, discrete or continuous).
    :param beta: precision of the Boltzmann model the robot assumes for the person.
    :param n_hypotheses: number of hypotheses of the library (needed for continuous libraries).
    :param prior: prior over the hypotheses; uniform if omitted.
    :param repeat_rule: what to do when the next decision at the same state is a pair just answered.
    :param max_queries_per_step: safety cap on queries at one state; the agent acts once it is reached.
    """

    def __init__(
        self,
        library: HypothesisLibrary | ActorCriticLibrary,
        strategy: DiscreteStrategy | ContinuousStrategy,
        beta: float,
        *,
        n_hypotheses: int | None = None,
        prior: np.ndarray | None = None,
        repeat_rule: RepeatRule = RepeatRule.EXCLUDE,
        max_queries_per_step: int = 10,
    ) -> None:
        if max_queries_per_step < 0:
            raise ValueRangeError("max_queries_per_step must be non-negative")
        self.library = library
        self.strategy = strategy
        self.beta = float(beta)
        self.repeat_rule = RepeatRule(repeat_rule)
        self.max_queries_per_step = max_queries_per_step
        self.continuous = isinstance(strategy, ContinuousStrategy)
        size = n_hypotheses if n_hypotheses is not None else library.n_hypotheses  # type: ignore[union-attr]
        self.belief = Belief(size, prior)
        self._obs: Any = None
        self._q: np.ndarray | None = None
        self._asked: list[tuple[Any, int, np.ndarray]] = []
        self._open: Decision | None = None
        self.n_queries = 0
        self.n_reused_answers = 0

    @property
    def queries_at_state(self) -> int:
        """Number of queries answered at the current state."""
        return len(self._asked)

    @property
    def current_q(self) -> np.ndarray | None:
        """Q[N, A] at the current state (discrete libraries only)."""
        return self._q

    def observe(self, obs: Any) -> None:
        """Enter a new state: compute its Q-values once and forget the pairs answered at the last one."""
        self._obs = obs
        self._q = None if self.continuous else np.asarray(self.library.q_values(obs), dtype=float)  # type: ignore[union-attr]
        self._asked = []
        self._open = None

    def decide(self, rng: np.random.Generator) -> Decision:
        """Act or ask at the current state, applying the repeat rule and the per-state cap."""
        if self._obs is None and self._q is None:
            raise AgentStateError("decide() needs observe() first")
        while True:
            decision = self._strategy_decision(rng)
            if not decision.is_query:
                self._open = None
                return decision
            if self.queries_at_state >= self.max_queries_per_step:
                self._open = None
                return dataclasses.replace(decision, kind=DecisionKind.ACT, pair=None, option_q=None)
            previous = self._asked[-1] if self._asked else None
            if (
                self.repeat_rule is RepeatRule.REUSE
                and previous is not None
                and not self.continuous
                and normalise_pair(*decision.pair) == previous[0]
            ):
                self._reuse_answer(previous)
                continue
            self._open = decision
            return decision

    def learn(self, decision: Decision, chosen: int) -> None:
        """Update the belief with the answer to ``decision``: ``chosen`` is 0 or 1, the preferred option."""
        if decision is not self._open or decision.option_q is None:
            raise AgentStateError("learn() takes the open query returned by the last decide()")
        if chosen not in (0, 1):
            raise ValueRangeError(f"chosen must be 0 or 1, got {chosen!r}")
        option_q = decision.option_q
        self.belief.update(option_q[:, chosen], option_q[:, 1 - chosen], self.beta)
        key = None if self.continuous else normalise_pair(*decision.pair)
        self._asked.append((key, chosen, option_q))
        self.n_queries += 1
        self._open = None

    def act(self) -> Any:
        """The action of the evaluation policy at the current state, without asking."""
        weights = self.belief.posterior()
        if self.continuous:
            return weights @ np.asarray(self.library.actions(self._obs), dtype=float)  # type: ignore[union-attr]
        return int(np.argmax(weights @ self._q))

    def reset(self, keep_belief: bool = False) -> None:
        """Start a new episode; the belief returns to the prior unless ``keep_belief``."""
        if not keep_belief:
            self.belief.reset()
        self._obs = None
        self._q = None
        self._asked = []
        self._open = None
        self.n_queries = 0
        self.n_reused_answers = 0

    def _strategy_decision(self, rng: np.random.Generator) -> Decision:
        weights = self.belief.posterior()
        if self.continuous:
            return self.strategy.decide(self.library, self._obs, weights, self.beta, rng)  # type: ignore[call-arg]
        excluded = {entry[0] for entry in self._asked} if self.repeat_rule is RepeatRule.EXCLUDE else ()
        return self.strategy.decide(self._q, weights, self.beta, rng, excluded)  # type: ignore[call-arg]

    def _reuse_answer(self, previous: tuple[Any, int, np.ndarray]) -> None:
        """The original prototype's handling of a repeated pair: apply the last answer's likelihood again."""
        _, chosen, option_q = previous
        self.belief.update(option_q[:, chosen], option_q[:, 1 - chosen], self.beta)
        self._asked.append(previous)
        self.n_reused_answers += 1
