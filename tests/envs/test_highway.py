"""The driving env: registration, gymnasium contract, reward parts on constructed states, episode ends, tasks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from highway_env.vehicle.behavior import IDMVehicle

from backend.envs.errors import EnvError, TaskError
from backend.envs.highway import (
    CONDITIONED_ENV_ID,
    ENV_ID,
    FASTER,
    IDLE,
    LANE_LEFT,
    LANE_RIGHT,
    SLOWER,
    InterjectHighwayEnv,
    combine_reward,
    register_envs,
    traffic_state,
)
from backend.envs.tasks import ENCODING_SIZE, PRIORS, default_task, sample_task

LANE_WIDTH = 4.0


def place_scene(env: InterjectHighwayEnv, ego_lane: int, ego_x: float, ego_speed: float, others=()) -> None:
    """Replace the traffic by an ego car and IDM cars at given (lane, x, speed), all heading along the road."""
    road = env.road
    ego = env.action_type.vehicle_class(road, np.array([ego_x, ego_lane * LANE_WIDTH]), 0.0, ego_speed)
    vehicles = [ego]
    for lane, x, speed in others:
        vehicles.append(IDMVehicle(road, np.array([x, lane * LANE_WIDTH]), 0.0, speed, target_speed=speed or None))
    road.vehicles = vehicles
    env.controlled_vehicles = [ego]


@pytest.fixture
def env() -> InterjectHighwayEnv:
    environment = InterjectHighwayEnv(task=default_task())
    environment.reset(seed=0)
    return environment


@pytest.mark.parametrize("env_id", [ENV_ID, CONDITIONED_ENV_ID])
def test_registered_envs_pass_gymnasium_check_env(env_id: str) -> None:
    register_envs()  # idempotent: already registered on import
    environment = gym.make(env_id)
    check_env(environment.unwrapped)
    assert environment.unwrapped.config["vehicles_count"] == 50


def test_paper_configuration() -> None:
    config = InterjectHighwayEnv().config
    assert (config["lanes_count"], config["vehicles_count"], config["duration"]) == (4, 50, 40)
    assert (config["simulation_frequency"], config["policy_frequency"]) == (15, 1)
    assert config["observation"]["type"] == "Kinematics" and config["action"]["type"] == "DiscreteMetaAction"
    environment = InterjectHighwayEnv()
    obs, _ = environment.reset(seed=1)
    assert obs.shape == (5, 5) and environment.action_space.n == 5
    assert len(environment.road.vehicles) == 51


def test_reward_parts_on_a_constructed_state(env: InterjectHighwayEnv) -> None:
    # ego in lane 1 at 23 m/s, a car 15 m ahead in the same lane; task: lane 3, 25 ± 5 m/s, 30 m gap
    place_scene(env, ego_lane=1, ego_x=100.0, ego_speed=23.0, others=[(1, 115.0, 23.0), (2, 90.0, 25.0)])
    parts = env.reward_parts()
    assert parts == {
        "collision": 0.0,
        "lane": 1 - 2 / 3,
        "speed": pytest.approx(1 - 2 / 5, abs=1e-12),
        "lane_change": 0.0,
        "acceleration_change": 0.0,
        "following": pytest.approx(1 - 15 / 30, abs=1e-12),
        "on_road": 1.0,
    }
    # weights: collision -1, lane 0.1, speed 0.4, lane change -0.1, accel change -0.1, following -1
    total = 0.1 * (1 / 3) + 0.4 * 0.6 - 1.0 * 0.5
    expected = (total - (-2.2)) / (0.5 - (-2.2))
    assert combine_reward(parts, env.reward_weights()) == pytest.approx(expected, abs=1e-12)


def test_speed_and_following_parts_vanish_outside_their_ranges(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=3, ego_x=100.0, ego_speed=31.0, others=[(3, 140.0, 25.0)])
    parts = env.reward_parts()
    assert (parts["lane"], parts["speed"], parts["following"]) == (1.0, 0.0, 0.0)
    place_scene(env, ego_lane=0, ego_x=100.0, ego_speed=20.0)  # nobody ahead: no following penalty
    parts = env.reward_parts()
    assert (parts["lane"], parts["speed"], parts["following"]) == (0.0, 0.0, 0.0)
    assert combine_reward(parts, env.reward_weights()) == pytest.approx(2.2 / 2.7, abs=1e-12)


def test_off_road_reward_is_zero(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=1, ego_x=100.0, ego_speed=25.0)
    env.vehicle.position[1] = 40.0  # far outside the 4 lanes
    parts = env.reward_parts()
    assert parts["on_road"] == 0.0
    assert combine_reward(parts, env.reward_weights()) == 0.0


def test_lane_change_part_counts_lane_changes_begun(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=1, ego_x=100.0, ego_speed=25.0)
    fired = [env.step(action)[4]["rewards"]["lane_change"] for action in (LANE_LEFT, IDLE, LANE_LEFT, LANE_RIGHT)]
    # the second LANE_LEFT is at the leftmost lane already: no change begins
    assert fired == [1.0, 0.0, 0.0, 1.0]


def test_acceleration_change_part_fires_on_changes_of_command_only(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=1, ego_x=100.0, ego_speed=25.0)
    actions = (FASTER, FASTER, SLOWER, IDLE, SLOWER, SLOWER, LANE_LEFT, FASTER)
    fired = [env.step(action)[4]["rewards"]["acceleration_change"] for action in actions]
    assert fired == [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0]


def test_step_reward_is_the_combination_of_the_reported_parts(env: InterjectHighwayEnv) -> None:
    for action in (FASTER, IDLE, LANE_RIGHT):
        _, reward, _, _, info = env.step(action)
        assert reward == combine_reward(info["rewards"], env.reward_weights())
        assert 0.0 <= reward <= 1.0


def test_crash_terminates_with_the_collision_part(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=2, ego_x=100.0, ego_speed=25.0, others=[(2, 110.0, 0.0)])
    _, _, terminated, truncated, info = env.step(IDLE)
    assert terminated and not truncated
    assert info["rewards"]["collision"] == 1.0 and info["crashed"]


def test_episode_is_truncated_at_40_simulated_seconds(env: InterjectHighwayEnv) -> None:
    place_scene(env, ego_lane=1, ego_x=100.0, ego_speed=25.0)
    for second in range(1, 41):
        _, _, terminated, truncated, info = env.step(IDLE)
        assert not terminated
        assert truncated == (second == 40)
    assert len(info["substeps"]) == 15 and info["substeps"][-1].time == pytest.approx(40.0)


def test_invalid_action_is_rejected(env: InterjectHighwayEnv) -> None:
    with pytest.raises(EnvError):
        env.step(5)


def test_task_from_reset_options_overrides_for_one_episode(rng: np.random.Generator) -> None:
    fixed, other = default_task(), sample_task(rng)
    environment = InterjectHighwayEnv(task=fixed)
    _, info = environment.reset(seed=2, options={"task": other})
    assert environment.task == other and info["task"] == other
    environment.reset(seed=2)
    assert environment.task == fixed
    environment.reset(seed=2, options={"task": other.encode()})
    assert environment.task.preferred_lane == other.preferred_lane
    assert environment.task.desired_speed == pytest.approx(other.desired_speed, abs=1e-5)


def test_tasks_from_the_prior_follow_the_seed_and_leave_the_traffic_alone() -> None:
    environment = InterjectHighwayEnv()
    environment.reset(seed=11)
    first_task, first_traffic = environment.task, traffic_state(environment.road)
    environment.reset(seed=12)
    assert environment.task != first_task
    environment.reset(seed=11)
    assert environment.task == first_task
    environment.reset(seed=11, options={"task": default_task()})
    assert np.array_equal(traffic_state(environment.road), first_traffic)


def test_the_configured_prior_draws_and_encodes_the_tasks() -> None:
    narrow = InterjectHighwayEnv(config={"task_prior": "v1"}, conditioned=True)
    narrow.reset(seed=0)
    assert narrow.prior is PRIORS["v1"] and PRIORS["v1"].contains(narrow.task)
    wide = InterjectHighwayEnv(config={"task_prior": "v2"}, conditioned=True)
    assert wide.prior is PRIORS["v2"] and InterjectHighwayEnv().prior is PRIORS["v2"]
    weights = []
    for seed in range(40):
        obs, _ = wide.reset(seed=seed)
        weights.append(wide.task.lane_weight)
        np.testing.assert_array_equal(obs[25 : 25 + ENCODING_SIZE], wide.task.encode(PRIORS["v2"]))
    assert max(weights) > 0.3  # beyond v1's range: drawn from v2
    wide.reset(seed=0, options={"task": wide.task.encode(PRIORS["v2"])})  # an encoding decodes under v2
    assert wide.task.lane_weight == pytest.approx(weights[-1], abs=1e-6)
    with pytest.raises(TaskError, match="unknown task prior"):
        InterjectHighwayEnv(config={"task_prior": "v9"}).reset(seed=0)


def test_conditioned_observation_appends_task_and_last_command(rng: np.random.Generator) -> None:
    task = sample_task(rng)
    environment = gym.make(CONDITIONED_ENV_ID, task=task)
    obs, _ = environment.reset(seed=4)
    assert obs.shape == (25 + ENCODING_SIZE + 3,) and environment.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[25 : 25 + ENCODING_SIZE], task.encode())
    np.testing.assert_array_equal(obs[-3:], [0, 0, 1])
    obs, *_ = environment.step(SLOWER)
    np.testing.assert_array_equal(obs[-3:], [0, 1, 0])
    obs, *_ = environment.step(FASTER)
    np.testing.assert_array_equal(obs[-3:], [1, 0, 0])
