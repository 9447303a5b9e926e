"""The continuous Q-library of the pushing task: a goal-conditioned actor-critic bound to N goal hypotheses.

Implements :class:`backend.querying.ActorCriticLibrary`: ``actions(obs)`` is one batched actor call for the N
goals and ``q(obs, actions)`` one batched critic call for N goals x K actions. Observations are the env's
observation dicts; their ``desired_goal`` is never read (the robot does not know it), each hypothesis's goal
takes its place.
"""

from __future__ import annotations

import numpy as np

from models.pushing.network import GoalConditionedActorCritic


class GoalLibrary:
    """N goal hypotheses of one :class:`GoalConditionedActorCritic` (their first-layer halves precomputed)."""

    def __init__(self, network: GoalConditionedActorCritic, goals: np.ndarray) -> None:
        self.network = network
        self.goals = np.asarray(goals, dtype=np.float32)
        self._actor_features, self._critic_features = network.goal_features(self.goals)
        self.action_low = -np.ones(network.action_dim)
        self.action_high = np.ones(network.action_dim)

    @property
    def n_hypotheses(self) -> int:
        return self.goals.shape[0]

    def actions(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """pi(s; omega_n) for every hypothesis (N, d), float64 for the querying core."""
        visible = self.network.layout.visible(obs)
        return self.network.actions_from_features(visible, self._actor_features).astype(np.float64)

    def q(self, obs: dict[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        """Q(s, a_k; omega_n) for every hypothesis and every row of ``actions`` (K, d): (N, K), float64."""
        visible = self.network.layout.visible(obs)
        return self.network.q_from_features(visible, self._critic_features, actions).astype(np.float64)
