"""A small random-weight goal-conditioned actor-critic with the pushing env's input layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from backend.envs.pushing import ACTION_SIZE, GOAL_SIZE, OBSERVATION_SIZE
from models.mlp import DenseLayer
from models.pushing.artifact import export_network
from models.pushing.network import GoalConditionedActorCritic, InputLayout

LAYOUT = InputLayout(
    {
        "achieved_goal": (0, GOAL_SIZE),
        "desired_goal": (GOAL_SIZE, 2 * GOAL_SIZE),
        "observation": (2 * GOAL_SIZE, 2 * GOAL_SIZE + OBSERVATION_SIZE),
    }
)


def random_layer(rng: np.random.Generator, n_in: int, n_out: int, scale: float = 1.0) -> DenseLayer:
    weight = rng.normal(0.0, scale / np.sqrt(n_in), size=(n_out, n_in))
    return DenseLayer(weight.astype(np.float32), rng.normal(0.0, 0.1, size=n_out).astype(np.float32))


def random_actor_critic(rng: np.random.Generator, hidden: int = 16, q_scale: float = 5.0) -> GoalConditionedActorCritic:
    """Random weights; inputs are scaled up so that goals 0.1 m apart give visibly different Q and actions."""
    size = LAYOUT.size
    actor = [random_layer(rng, size, hidden, 20.0), random_layer(rng, hidden, hidden)]
    mean = random_layer(rng, hidden, ACTION_SIZE)
    critics = [
        [
            random_layer(rng, size + ACTION_SIZE, hidden, 20.0),
            random_layer(rng, hidden, hidden),
            random_layer(rng, hidden, 1, q_scale),
        ]
        for _ in range(2)
    ]
    return GoalConditionedActorCritic(actor, mean, critics, LAYOUT)


def shipped_random_actor_critic(rng: np.random.Generator, directory: Path) -> Path:
    """A random actor-critic written as a shipped artifact (weights and manifest) in ``directory``."""
    export_network(random_actor_critic(rng), directory, {"steps": 0, "note": "random weights for tests"})
    return directory
