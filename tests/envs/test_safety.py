"""The driving robot's safety filter: exact lookahead that leaves the env untouched, and its choice of action."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.vehicle.objects import Obstacle

from backend.envs.highway import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER, InterjectHighwayEnv, traffic_state
from backend.envs.safety import SafetyFilter, safety_filter


def env_with_obstacle_ahead(distance: float = 30.0) -> InterjectHighwayEnv:
    """Seed 0's traffic with a stopped obstacle ``distance`` metres ahead of the ego car, which is in the
    rightmost lane at 25 m/s: keeping the lane or speeding up hits it, a change to the left does not."""
    env = InterjectHighwayEnv(fast=True)
    env.reset(seed=0)
    ego = env.vehicle
    assert ego.lane_index[2] == 3  # the rightmost lane: LANE_RIGHT keeps it
    lane = env.road.network.get_lane(ego.lane_index)
    s, _ = lane.local_coordinates(ego.position)
    env.road.objects.append(Obstacle(env.road, lane.position(s + distance, 0), lane.heading_at(s + distance)))
    return env


def test_crash_step_says_when_each_action_crashes():
    env = env_with_obstacle_ahead()
    assert env.crash_step(FASTER, 2) == 1
    assert env.crash_step(IDLE, 1) is None  # one second is not enough to reach it...
    assert env.crash_step(IDLE, 2) == 2  # ...two are
    assert env.crash_step(LANE_RIGHT, 2) == 2
    assert env.crash_step(LANE_LEFT, 2) is None


def test_crash_step_leaves_the_env_exactly_as_it_was():
    looked, untouched = env_with_obstacle_ahead(), env_with_obstacle_ahead()
    before = traffic_state(looked.road).copy()
    for action in range(5):
        looked.crash_step(action, 2)
    assert np.array_equal(traffic_state(looked.road), before)
    for action in (LANE_LEFT, IDLE, SLOWER):  # the future too: the random generators are restored
        obs_a, reward_a, *_ = looked.step(action)
        obs_b, reward_b, *_ = untouched.step(action)
        assert np.array_equal(obs_a, obs_b)
        assert reward_a == reward_b
        assert np.array_equal(traffic_state(looked.road), traffic_state(untouched.road))


def test_the_filter_keeps_a_safe_choice_and_replaces_a_crashing_one():
    env = env_with_obstacle_ahead()
    keeps = SafetyFilter(2).choose(env, np.array([1.0, 0.0, 0.0, 0.5, 0.2]))
    assert (keeps.action, keeps.overridden, keeps.crash_step) == (LANE_LEFT, False, None)
    replaced = SafetyFilter(2).choose(env, np.array([0.0, 1.0, 0.0, 0.5, 0.2]))
    assert (replaced.proposed, replaced.action, replaced.overridden) == (IDLE, LANE_LEFT, True)
    assert replaced.crash_step is None
    _, _, terminated, _, _ = env.step(replaced.action)
    assert not terminated


def test_a_one_step_filter_misses_the_crash_two_steps_away():
    env = env_with_obstacle_ahead()
    choice = SafetyFilter(1).choose(env, np.array([0.0, 1.0, 0.0, 0.5, 0.2]))
    assert (choice.action, choice.overridden) == (IDLE, False)


class _ScriptedCrashes:
    """Stands in for the env where only the filter's choice logic is under test: every action crashes."""

    def __init__(self, steps: dict[int, int]) -> None:
        self.steps = steps

    def crash_step(self, action: int, policy_steps: int) -> int | None:
        return self.steps[action]


def test_when_every_action_crashes_the_latest_crash_is_taken_ties_by_expected_q():
    env = _ScriptedCrashes({0: 1, 1: 2, 2: 1, 3: 2, 4: 1})
    choice = SafetyFilter(2).choose(env, np.array([0.9, 0.1, 0.0, 0.5, 0.2]))
    assert (choice.action, choice.proposed, choice.crash_step) == (3, 0, 2)


def test_settings():
    assert safety_filter(0) is None
    assert safety_filter(2) == SafetyFilter(2)
    with pytest.raises(ValueError, match="0 \\(off\\) or more"):
        safety_filter(-1)
    with pytest.raises(ValueError, match="at least one policy step"):
        SafetyFilter(0)
