"""The pushing Q-library against per-goal evaluation, and continuous EVOI on it against a brute-force EVOI."""

from __future__ import annotations

import numpy as np
import pytest

from backend.envs.pushing import PlanarPushEnv, sample_goals
from backend.querying import ContinuousEVOIStrategy, evoi_reference
from backend.querying.continuous import continuous_evoi, evaluate_candidates, sample_action_pairs
from models.pushing.library import GoalLibrary
from tests.models.pushing.factories import LAYOUT, random_actor_critic


def single_goal_q(network, obs, goal, action) -> float:
    """Q of one goal and one action through the full input (no split first layer): the slow reference."""
    x = np.concatenate([LAYOUT.flatten(dict(obs, desired_goal=goal)), action]).astype(np.float32)
    values = []
    for critic in network.critic_layers:
        h = x
        for k, layer in enumerate(critic):
            h = layer.weight @ h + layer.bias
            if k < len(critic) - 1:
                h = np.maximum(h, 0.0)
        values.append(float(h[0]))
    return min(values)


def single_goal_action(network, obs, goal) -> np.ndarray:
    h = LAYOUT.flatten(dict(obs, desired_goal=goal))
    for layer in network.actor_layers:
        h = np.maximum(layer.weight @ h + layer.bias, 0.0)
    return np.tanh(network.mean_layer.weight @ h + network.mean_layer.bias)


@pytest.fixture
def setting():
    # A seed whose random critic ranks the candidates differently under different goals (so EVOI is not 0).
    rng = np.random.default_rng(3)
    network = random_actor_critic(rng)
    goals = sample_goals(rng, 6)
    obs, _ = PlanarPushEnv().reset(seed=5)
    return network, goals, obs, rng


def test_batched_calls_equal_one_goal_at_a_time(setting, rng):
    network, goals, obs, _ = setting
    library = GoalLibrary(network, goals)
    actions = rng.uniform(-1, 1, size=(7, 2))
    expected_q = [[single_goal_q(network, obs, g, a) for a in actions] for g in goals]
    np.testing.assert_allclose(library.q(obs, actions), expected_q, rtol=1e-5, atol=1e-5)
    expected_pi = [single_goal_action(network, obs, g) for g in goals]
    np.testing.assert_allclose(library.actions(obs), expected_pi, rtol=1e-5, atol=1e-6)


def test_continuous_evoi_on_the_library_equals_a_brute_force_eq3(setting):
    network, goals, obs, rng = setting
    library = GoalLibrary(network, goals)
    weights = rng.dirichlet(np.ones(len(goals)))
    pairs = sample_action_pairs(library.action_low, library.action_high, 5, rng)
    candidates = evaluate_candidates(library, obs, weights, pairs)
    # Brute force: every hypothesis's Q over the same candidate set, one goal and one action at a time, and
    # EVOI with explicit posteriors for each pair (columns: N actors, the posterior mean, then the pairs' options).
    q = np.array([[single_goal_q(network, obs, g, a) for a in candidates.actions] for g in goals])
    first = len(goals) + 1
    brute = [evoi_reference(q, weights, 10.0, first + 2 * k, first + 2 * k + 1) for k in range(5)]
    np.testing.assert_allclose(continuous_evoi(candidates, weights, 10.0), brute, rtol=1e-5, atol=1e-5)  # float32 nets
    assert max(brute) > 1e-4  # the random critic makes the answers informative


def test_sampled_candidates_are_reproducible_from_the_seed(setting, rng):
    network, goals, obs, _ = setting
    library = GoalLibrary(network, goals)
    weights = rng.dirichlet(np.ones(len(goals)))
    strategy = ContinuousEVOIStrategy(c=0.0, n_pairs=8)
    first = strategy.decide(library, obs, weights, 10.0, np.random.default_rng(3))
    second = strategy.decide(library, obs, weights, 10.0, np.random.default_rng(3))
    other = strategy.decide(library, obs, weights, 10.0, np.random.default_rng(4))
    np.testing.assert_array_equal(first.candidates, second.candidates)
    np.testing.assert_array_equal(first.scores, second.scores)
    np.testing.assert_array_equal(first.pair[0], second.pair[0])
    assert not np.array_equal(first.candidates, other.candidates)
    expected = sample_action_pairs(library.action_low, library.action_high, 8, np.random.default_rng(3))
    np.testing.assert_array_equal(first.candidates, expected)
