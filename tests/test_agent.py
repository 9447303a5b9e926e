"""The online agent: decide, learn, act; the repeat rule and the per-state cap."""

from __future__ import annotations

import numpy as np
import pytest

from backend.agent import AgentStateError, ContinuousAgent, OnlineAgent
from backend.querying import (
    ArgmaxHuman,
    Belief,
    ContinuousEVOIStrategy,
    EVOIStrategy,
    RandomStrategy,
    RepeatRule,
    UncertaintyStrategy,
)
from tests.querying.test_continuous import QuadraticLibrary


class FixedLibrary:
    """The same Q[N, A] at every observation."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = q

    @property
    def n_hypotheses(self) -> int:
        return self.q.shape[0]

    def q_values(self, obs):
        return self.q


Q = np.array([[1.0, 0.0, 0.6], [0.0, 1.0, 0.6], [0.2, 0.3, 1.0]])


def test_learning_from_answers_matches_a_hand_updated_belief(rng):
    agent = OnlineAgent(FixedLibrary(Q), EVOIStrategy(0.0), beta=5.0)
    agent.observe("s0")
    reference = Belief(3)
    expert = ArgmaxHuman()
    decision = agent.decide(rng)
    while decision.is_query:
        chosen = 0 if expert.prefers_first(Q[1, decision.pair[0]], Q[1, decision.pair[1]], rng) else 1
        agent.learn(decision, chosen)
        picked, other = decision.pair if chosen == 0 else decision.pair[::-1]
        reference.update_discrete(Q, picked, other, beta=5.0)
        decision = agent.decide(rng)
    np.testing.assert_allclose(agent.belief.posterior(), reference.posterior())
    assert agent.n_queries == agent.queries_at_state >= 1
    assert decision.action == agent.act()


def test_exclude_rule_never_asks_the_same_pair_twice_at_a_state(rng):
    agent = OnlineAgent(FixedLibrary(Q), RandomStrategy(1.0), beta=5.0, repeat_rule=RepeatRule.EXCLUDE)
    agent.observe(0)
    asked = []
    decision = agent.decide(rng)
    while decision.is_query:
        asked.append(decision.pair)
        agent.learn(decision, 0)
        decision = agent.decide(rng)
    assert len(asked) == len(set(asked)) == 1  # Random always asks the top two; a repeat becomes an act
    agent.observe(1)  # a new state forgets the answered pairs
    assert agent.decide(rng).is_query


def test_allow_rule_repeats_until_the_cap(rng):
    agent = OnlineAgent(
        FixedLibrary(Q), RandomStrategy(1.0), beta=5.0, repeat_rule=RepeatRule.ALLOW, max_queries_per_step=4
    )
    agent.observe(0)
    pairs = []
    decision = agent.decide(rng)
    while decision.is_query:
        pairs.append(decision.pair)
        agent.learn(decision, 0)
        decision = agent.decide(rng)
    assert len(pairs) == 4 and len(set(pairs)) == 1


def test_reuse_rule_reapplies_the_previous_answer_without_asking(rng):
    agent = OnlineAgent(
        FixedLibrary(Q), UncertaintyStrategy(0.0), beta=5.0, repeat_rule=RepeatRule.REUSE, max_queries_per_step=3
    )
    agent.observe(0)
    decision = agent.decide(rng)
    assert decision.is_query
    pair = decision.pair
    agent.learn(decision, 0)
    agent.decide(rng)
    # The same top-two pair came back: its answer was applied again (the original's double counting).
    assert agent.n_reused_answers >= 1
    reference = Belief(3)
    for _ in range(1 + agent.n_reused_answers):
        reference.update_discrete(Q, pair[0], pair[1], beta=5.0)
    np.testing.assert_allclose(agent.belief.posterior(), reference.posterior())


def test_learn_needs_the_open_query(rng):
    agent = OnlineAgent(FixedLibrary(Q), EVOIStrategy(0.0), beta=5.0)
    with pytest.raises(AgentStateError):
        agent.decide(rng)
    agent.observe(0)
    decision = agent.decide(rng)
    with pytest.raises(ValueError, match="0 or 1"):
        agent.learn(decision, 2)
    agent.learn(decision, 1)
    with pytest.raises(AgentStateError):
        agent.learn(decision, 1)  # already answered


def test_reset_returns_to_the_prior_unless_kept(rng):
    agent = OnlineAgent(FixedLibrary(Q), EVOIStrategy(0.0), beta=5.0)
    agent.observe(0)
    decision = agent.decide(rng)
    agent.learn(decision, 0)
    learned = agent.belief.posterior()
    agent.reset(keep_belief=True)
    np.testing.assert_allclose(agent.belief.posterior(), learned)
    agent.reset()
    np.testing.assert_allclose(agent.belief.posterior(), np.full(3, 1 / 3))


def test_continuous_agent_asks_and_acts_with_vectors(rng):
    library = QuadraticLibrary(rng.uniform(-1, 1, size=(5, 2)))
    agent = ContinuousAgent(library, ContinuousEVOIStrategy(c=1e-3, n_pairs=40), beta=10.0, n_hypotheses=5)
    true_goal = library.goals[2]
    expert = ArgmaxHuman()
    agent.observe(0.0)
    decision = agent.decide(rng)
    asked = 0
    while decision.is_query:
        q_first = -np.sum((decision.pair[0] - true_goal) ** 2)
        q_second = -np.sum((decision.pair[1] - true_goal) ** 2)
        agent.learn(decision, 0 if expert.prefers_first(q_first, q_second, rng) else 1)
        asked += 1
        decision = agent.decide(rng)
    assert asked >= 1
    assert decision.action.shape == (2,)
    assert int(np.argmax(agent.belief.posterior())) == 2


def test_each_agent_refuses_the_other_family_of_strategy(rng):
    library = QuadraticLibrary(rng.uniform(-1, 1, size=(5, 2)))
    with pytest.raises(TypeError, match="ContinuousAgent"):
        OnlineAgent(FixedLibrary(Q), ContinuousEVOIStrategy(c=1e-3), beta=1.0)  # type: ignore[arg-type]  # wrong on purpose
    with pytest.raises(TypeError, match="ContinuousStrategy"):
        ContinuousAgent(library, EVOIStrategy(0.0), beta=1.0, n_hypotheses=5)  # type: ignore[arg-type]  # wrong on purpose


def test_continuous_agent_decides_only_after_observing(rng):
    library = QuadraticLibrary(rng.uniform(-1, 1, size=(5, 2)))
    agent = ContinuousAgent(library, ContinuousEVOIStrategy(c=1e-3, n_pairs=4), beta=1.0, n_hypotheses=5)
    with pytest.raises(AgentStateError):
        agent.decide(rng)
