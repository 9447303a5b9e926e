"""The online agents: a Q-library, a belief over its hypotheses and a querying strategy.

One decision point (one state) goes::

    agent.observe(obs)                 # new state: Q[N, A] computed once, answered pairs forgotten
    decision = agent.decide(rng)       # act, or ask a pair
    while decision.is_query:
        chosen = ...                   # 0 if the person prefers decision.pair[0], 1 otherwise
        agent.learn(decision, chosen)  # exact Bayes update (Eq. 2)
        decision = agent.decide(rng)   # decide again at the same state (it may ask again)
    env.step(decision.action)

:class:`OnlineAgent` (discrete actions, a :class:`HypothesisLibrary` and a
:class:`~backend.querying.DiscreteStrategy`) and :class:`ContinuousAgent` (vector actions, an
:class:`~backend.querying.ActorCriticLibrary` and a :class:`~backend.querying.ContinuousStrategy`) share
the belief, the per-state cap and the query bookkeeping of :class:`QueryingAgent`; each pairs its library
with the one strategy family that reads it, so a checker sees every call. The same agents drive the
simulations (with a simulated expert) and the study server (with a person).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, Generic, NamedTuple, Protocol, TypeVar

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
from backend.querying.strategies import Pair, normalise_pair

ActionT = TypeVar("ActionT")
ObsT = TypeVar("ObsT")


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


class Answer(NamedTuple):
    """One answer at the current state: the unordered pair asked (None for vector actions), the option
    chosen (0 or 1) and both options' Q under every hypothesis (N, 2)."""

    pair: Pair | None
    chosen: int
    option_q: np.ndarray


class QueryingAgent(ABC, Generic[ActionT]):
    """What both agents share: the belief, the per-state cap on queries and the answers at this state.

    :param n_hypotheses: number of hypotheses N of the library.
    :param beta: precision of the Boltzmann model the robot assumes for the person.
    :param prior: prior over the hypotheses; uniform if omitted.
    :param max_queries_per_step: safety cap on queries at one state; the agent acts once it is reached.
    """

    def __init__(self, n_hypotheses: int, beta: float, prior: np.ndarray | None, max_queries_per_step: int) -> None:
        if max_queries_per_step < 0:
            raise ValueRangeError("max_queries_per_step must be non-negative")
        self.beta = float(beta)
        self.max_queries_per_step = max_queries_per_step
        self.belief = Belief(n_hypotheses, prior)
        self._asked: list[Answer] = []
        self._open: Decision | None = None
        self.n_queries = 0
        self.n_reused_answers = 0

    @property
    def queries_at_state(self) -> int:
        """Number of queries answered at the current state."""
        return len(self._asked)

    @abstractmethod
    def observe(self, obs: Any) -> None:
        """Enter a new state and forget the pairs answered at the last one."""

    @abstractmethod
    def act(self) -> ActionT:
        """The action of the evaluation policy at the current state, without asking."""

    @property
    @abstractmethod
    def _observed(self) -> bool:
        """Whether observe() has given the agent a state to decide at."""

    @abstractmethod
    def _strategy_decision(self, rng: np.random.Generator) -> Decision:
        """The strategy's decision at the current state under the current posterior."""

    @abstractmethod
    def _pair_key(self, decision: Decision) -> Pair | None:
        """The key under which an answered pair is remembered at this state (None: not compared)."""

    def _repeats_last_answer(self, decision: Decision) -> bool:
        """Whether ``decision`` asks again what was just answered and the last answer is reused instead."""
        return False

    def decide(self, rng: np.random.Generator) -> Decision:
        """Act or ask at the current state, applying the repeat rule and the per-state cap."""
        if not self._observed:
            raise AgentStateError("decide() needs observe() first")
        while True:
            decision = self._strategy_decision(rng)
            if not decision.is_query:
                self._open = None
                return decision
            if self.queries_at_state >= self.max_queries_per_step:
                self._open = None
                return dataclasses.replace(decision, kind=DecisionKind.ACT, pair=None, option_q=None)
            if self._repeats_last_answer(decision):
                self._reuse_answer(self._asked[-1])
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
        self._asked.append(Answer(self._pair_key(decision), chosen, option_q))
        self.n_queries += 1
        self._open = None

    def reset(self, keep_belief: bool = False) -> None:
        """Start a new episode; the belief returns to the prior unless ``keep_belief``."""
        if not keep_belief:
            self.belief.reset()
        self._forget_state()
        self.n_queries = 0
        self.n_reused_answers = 0

    def _forget_state(self) -> None:
        """Drop the current state and its answers (a subclass also drops what it computed there)."""
        self._asked = []
        self._open = None

    def _reuse_answer(self, previous: Answer) -> None:
        """The original prototype's handling of a repeated pair: apply the last answer's likelihood again."""
        option_q = previous.option_q
        self.belief.update(option_q[:, previous.chosen], option_q[:, 1 - previous.chosen], self.beta)
        self._asked.append(previous)
        self.n_reused_answers += 1


class OnlineAgent(QueryingAgent[int]):
    """Acts with discrete actions and asks a person pairwise action queries when its strategy says so.

    :param library: the Q-library of the N hypotheses.
    :param strategy: the querying rule (EVOI, Uncertainty or Random).
    :param beta: precision of the Boltzmann model the robot assumes for the person.
    :param prior: prior over the hypotheses; uniform if omitted.
    :param repeat_rule: what to do when the next decision at the same state is a pair just answered.
    :param max_queries_per_step: safety cap on queries at one state; the agent acts once it is reached.
    """

    def __init__(
        self,
        library: HypothesisLibrary,
        strategy: DiscreteStrategy,
        beta: float,
        *,
        prior: np.ndarray | None = None,
        repeat_rule: RepeatRule = RepeatRule.EXCLUDE,
        max_queries_per_step: int = 10,
    ) -> None:
        if not isinstance(strategy, DiscreteStrategy):
            raise TypeError(f"OnlineAgent takes a DiscreteStrategy, got {type(strategy).__name__} (ContinuousAgent?)")
        super().__init__(library.n_hypotheses, beta, prior, max_queries_per_step)
        self.library = library
        self.strategy = strategy
        self.repeat_rule = RepeatRule(repeat_rule)
        self._q: np.ndarray | None = None

    @property
    def current_q(self) -> np.ndarray | None:
        """Q[N, A] at the current state."""
        return self._q

    def observe(self, obs: Any) -> None:
        """Enter a new state: compute its Q-values once and forget the pairs answered at the last one."""
        self._forget_state()
        self._q = np.asarray(self.library.q_values(obs), dtype=float)

    def expected_q(self) -> np.ndarray:
        """The posterior-expected Q of every action at the current state (what the robot acts on)."""
        return self.belief.posterior() @ self._observed_q()

    def act(self) -> int:
        """The action of highest posterior-expected Q at the current state, without asking."""
        return int(np.argmax(self.expected_q()))

    @property
    def _observed(self) -> bool:
        return self._q is not None

    def _observed_q(self) -> np.ndarray:
        if self._q is None:
            raise AgentStateError("the agent needs observe() first")
        return self._q

    def _strategy_decision(self, rng: np.random.Generator) -> Decision:
        excluded: set[Pair] = set()
        if self.repeat_rule is RepeatRule.EXCLUDE:
            excluded = {answer.pair for answer in self._asked if answer.pair is not None}
        return self.strategy.decide(self._observed_q(), self.belief.posterior(), self.beta, rng, excluded)

    def _pair_key(self, decision: Decision) -> Pair:
        first, second = decision.query_pair
        return normalise_pair(int(first), int(second))

    def _repeats_last_answer(self, decision: Decision) -> bool:
        return (
            self.repeat_rule is RepeatRule.REUSE
            and bool(self._asked)
            and self._pair_key(decision) == self._asked[-1].pair
        )

    def _forget_state(self) -> None:
        super()._forget_state()
        self._q = None


class ContinuousAgent(QueryingAgent[np.ndarray], Generic[ObsT]):
    """Acts with vector actions and asks a person to compare two sampled actions when its strategy says so.

    Sampled pairs are never the same twice, so there is no repeat rule. ``ObsT`` is the library's
    observation type (a goal env's dict for pushing).

    :param library: the N task actor-critics.
    :param strategy: the continuous querying rule (EVOI, Uncertainty or Random).
    :param beta: precision of the Boltzmann model the robot assumes for the person.
    :param n_hypotheses: number of hypotheses of the library (an actor-critic library does not say).
    :param prior: prior over the hypotheses; uniform if omitted.
    :param max_queries_per_step: safety cap on queries at one state; the agent acts once it is reached.
    """

    def __init__(
        self,
        library: ActorCriticLibrary[ObsT],
        strategy: ContinuousStrategy,
        beta: float,
        *,
        n_hypotheses: int,
        prior: np.ndarray | None = None,
        max_queries_per_step: int = 10,
    ) -> None:
        if not isinstance(strategy, ContinuousStrategy):
            raise TypeError(f"ContinuousAgent takes a ContinuousStrategy, got {type(strategy).__name__}")
        super().__init__(n_hypotheses, beta, prior, max_queries_per_step)
        self.library = library
        self.strategy = strategy
        self._obs: ObsT | None = None

    def observe(self, obs: ObsT) -> None:
        """Enter a new state and forget the pairs answered at the last one."""
        self._forget_state()
        self._obs = obs

    def act(self) -> np.ndarray:
        """The posterior mean of the task actors' actions at the current state, without asking."""
        actions = np.asarray(self.library.actions(self._observed_obs()), dtype=float)
        mean: np.ndarray = self.belief.posterior() @ actions
        return mean

    @property
    def _observed(self) -> bool:
        return self._obs is not None

    def _observed_obs(self) -> ObsT:
        if self._obs is None:
            raise AgentStateError("the agent needs observe() first")
        return self._obs

    def _strategy_decision(self, rng: np.random.Generator) -> Decision:
        return self.strategy.decide(self.library, self._observed_obs(), self.belief.posterior(), self.beta, rng)

    def _pair_key(self, decision: Decision) -> None:
        return None

    def _forget_state(self) -> None:
        super()._forget_state()
        self._obs = None
