"""Held-out evaluation of the pushing actor: the deterministic policy given the true goal, on goals and starts
drawn from a seed that training never used (training draws from the env's own seeded generator).

The figure the issue asks for is the success rate (the block within the success radius of the goal at the end
of the episode, Fetch's ``is_success``) with its standard error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backend.envs.pushing import PlanarPushEnv, sample_goals
from models.pushing.library import GoalLibrary
from models.pushing.network import GoalConditionedActorCritic

#: Seed of the held-out goals and starts (training seeds are small integers).
HELD_OUT_SEED = 20_240_901


@dataclass(frozen=True)
class Evaluation:
    """Success of the goal-given policy over held-out episodes."""

    episodes: int
    success_rate: float
    se: float
    mean_final_distance: float

    def as_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "success_rate": round(self.success_rate, 4),
            "se": round(self.se, 4),
            "mean_final_distance_m": round(self.mean_final_distance, 4),
            "held_out_seed": HELD_OUT_SEED,
        }


def run_goal_given_episode(network: GoalConditionedActorCritic, goal: np.ndarray, env_seed: int) -> tuple[bool, float]:
    """One episode of the actor conditioned on the true ``goal``: (success at the end, final distance [m])."""
    env = PlanarPushEnv()
    obs, _ = env.reset(seed=env_seed, options={"goal": goal})
    library = GoalLibrary(network, goal[None, :])
    info: dict = {}
    for _ in range(env.config.horizon):
        obs, _, _, _, info = env.step(library.actions(obs)[0])
    return bool(info["is_success"]), float(np.linalg.norm(env.block - env.goal))


def evaluate(network: GoalConditionedActorCritic, episodes: int = 500, seed: int = HELD_OUT_SEED) -> Evaluation:
    """Success rate of the goal-given policy on ``episodes`` held-out goals and starts."""
    rng = np.random.default_rng(seed)
    goals = sample_goals(rng, episodes)
    env_seeds = rng.integers(2**31, size=episodes)
    results = [run_goal_given_episode(network, goal, int(s)) for goal, s in zip(goals, env_seeds, strict=True)]
    success = np.array([r[0] for r in results], dtype=float)
    se = float(success.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else 0.0
    return Evaluation(episodes, float(success.mean()), se, float(np.mean([r[1] for r in results])))
