"""Recorded reward features score a trajectory under any task exactly as the env would have."""

from __future__ import annotations

import numpy as np

from backend.envs.highway import InterjectHighwayEnv, task_reward
from backend.envs.tasks import sample_tasks


def test_features_reproduce_the_reward_under_the_own_and_another_task(rng):
    own, other = sample_tasks(rng, 2)
    env = InterjectHighwayEnv(config={"duration": 6}, conditioned=True)
    env.reset(seed=11, options={"task": own})
    actions, rewards, features = [], [], []
    for _ in range(6):
        action = int(rng.integers(5))
        _, reward, terminated, truncated, info = env.step(action)
        actions.append(action)
        rewards.append(reward)
        features.append(info["features"])
        if terminated or truncated:
            break
    assert [task_reward(f, own) for f in features] == rewards
    # The same trajectory driven with the other task's reward: identical traffic, the other task's rewards.
    replayed = InterjectHighwayEnv(config={"duration": 6}, conditioned=True)
    replayed.reset(seed=11, options={"task": other})
    other_rewards = [replayed.step(a)[1] for a in actions]
    np.testing.assert_array_equal([task_reward(f, other) for f in features], other_rewards)
