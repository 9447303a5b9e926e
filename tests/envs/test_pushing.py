"""The planar pushing task: quasi-static contact, the sparse goal reward, goal-env structure, the goal prior."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from backend.envs.errors import TaskError
from backend.envs.pushing import PlanarPushEnv, PushingConfig, goal_reached, push_step, sample_goals

CONFIG = PushingConfig()
CONTACT = CONFIG.pusher_radius + CONFIG.block_radius


def test_passes_gymnasium_env_checker():
    check_env(PlanarPushEnv(), skip_render_check=True)


def test_free_motion_moves_only_the_pusher():
    pusher, block = np.array([0.0, 0.0]), np.array([0.15, 0.0])
    new_pusher, new_block = push_step(pusher, block, np.array([0.0, 1.0]), CONFIG)
    np.testing.assert_allclose(new_pusher, [0.0, CONFIG.max_step])
    np.testing.assert_array_equal(new_block, block)


def test_pushing_along_the_line_of_centres_moves_the_block_by_the_overlap():
    pusher, block = np.array([0.0, 0.0]), np.array([CONTACT + 0.005, 0.0])
    new_pusher, new_block = push_step(pusher, block, np.array([1.0, 0.0]), CONFIG)
    np.testing.assert_allclose(new_pusher, [CONFIG.max_step, 0.0])
    np.testing.assert_allclose(new_block, [CONFIG.max_step + CONTACT, 0.0])


def test_discs_never_overlap_and_stay_on_the_table(rng):
    env = PlanarPushEnv()
    env.reset(seed=1)
    for _ in range(400):
        env.step(rng.uniform(-1, 1, size=2))
        assert np.linalg.norm(env.block - env.pusher) >= CONTACT - 1e-9
        assert np.all(np.abs(env.block) <= CONFIG.table_half - CONFIG.block_radius + 1e-12)
        assert np.all(np.abs(env.pusher) <= CONFIG.table_half - CONFIG.pusher_radius + 1e-12)


def test_block_against_the_edge_holds_the_pusher_back():
    limit = CONFIG.table_half - CONFIG.block_radius
    pusher, block = np.array([limit - CONTACT, 0.0]), np.array([limit, 0.0])
    new_pusher, new_block = push_step(pusher, block, np.array([1.0, 0.0]), CONFIG)
    np.testing.assert_allclose(new_block, [limit, 0.0])
    np.testing.assert_allclose(new_pusher, [limit - CONTACT, 0.0])


def test_dense_reward_is_minus_the_scaled_distance():
    env = PlanarPushEnv()
    achieved = np.array([[0.0, 0.0], [0.1, 0.0]])
    desired = np.array([[0.0, 0.0], [0.1, 0.05]])
    np.testing.assert_allclose(env.compute_reward(achieved, desired, {}), [0.0, -0.5], atol=1e-7)


def test_sparse_reward_is_zero_at_the_goal_and_minus_one_elsewhere():
    env = PlanarPushEnv(PushingConfig(reward="sparse"))
    achieved = np.array([[0.0, 0.0], [0.0, 0.0]])
    desired = np.array([[0.0, CONFIG.success_radius * 0.5], [0.0, CONFIG.success_radius * 1.5]])
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, {}), [0.0, -1.0])


def test_step_reward_and_success_follow_the_block():
    env = PlanarPushEnv()
    obs, info = env.reset(seed=0)
    assert not info["is_success"]
    np.testing.assert_array_equal(obs["achieved_goal"], env.block.astype(np.float32))
    env.goal = env.block.copy()
    _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert (terminated, truncated, info["is_success"]) == (False, False, True)
    assert reward == pytest.approx(-CONFIG.reward_scale * np.linalg.norm(env.block - env.goal))


def test_episode_truncates_at_the_horizon():
    env = PlanarPushEnv(PushingConfig(horizon=3))
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_reset_takes_a_goal_and_refuses_one_off_the_prior():
    env = PlanarPushEnv()
    obs, _ = env.reset(seed=0, options={"goal": [0.1, -0.05]})
    np.testing.assert_allclose(obs["desired_goal"], [0.1, -0.05], rtol=1e-6)
    with pytest.raises(TaskError):
        env.reset(seed=0, options={"goal": [0.3, 0.0]})


def test_goal_prior_covers_the_goal_square(rng):
    goals = sample_goals(rng, 4000)
    assert np.all(np.abs(goals) <= CONFIG.goal_half)
    np.testing.assert_allclose(goals.mean(axis=0), 0.0, atol=0.01)
    assert goals.min() < -0.19 and goals.max() > 0.19


def test_reset_is_reproducible_from_the_seed():
    first, second = PlanarPushEnv(), PlanarPushEnv()
    a, _ = first.reset(seed=7)
    b, _ = second.reset(seed=7)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not goal_reached(a["achieved_goal"], a["desired_goal"], CONFIG.success_radius)


def test_config_refuses_a_step_that_could_pass_through_the_block():
    with pytest.raises(TaskError):
        PushingConfig(max_step=0.06)
    with pytest.raises(TaskError):
        PushingConfig(reward="shaped")
