"""Snapshots, previews of the two options of a query, and replay from (seed, actions)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from backend.envs.errors import SnapshotError
from backend.envs.highway import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER, InterjectHighwayEnv, replay, traffic_state

REPO_ROOT = Path(__file__).resolve().parents[2]
ACTIONS = [IDLE, FASTER, LANE_LEFT, IDLE, SLOWER, LANE_RIGHT]


def run(env: InterjectHighwayEnv, actions: list[int]) -> list[tuple]:
    """Observation, reward, flags and full traffic after every sub-step of each action."""
    out = []
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        out.append((obs.copy(), reward, terminated, truncated, [t.copy() for t in env.traffic]))
    return out


def assert_same(first: list[tuple], second: list[tuple]) -> None:
    assert len(first) == len(second)
    for (obs_a, r_a, te_a, tr_a, traffic_a), (obs_b, r_b, te_b, tr_b, traffic_b) in zip(first, second, strict=True):
        assert np.array_equal(obs_a, obs_b) and (r_a, te_a, tr_a) == (r_b, te_b, tr_b)
        assert all(np.array_equal(a, b) for a, b in zip(traffic_a, traffic_b, strict=True))


@pytest.mark.parametrize("fast", [True, False])
def test_restore_then_continue_equals_never_leaving(fast: bool) -> None:
    env = InterjectHighwayEnv(fast=fast, record_traffic=True)
    env.reset(seed=8)
    env.step(IDLE)
    snapshot = env.snapshot()
    straight = run(env, ACTIONS[:3])
    run(env, [SLOWER, SLOWER])  # wander off
    env.restore(snapshot)
    assert_same(run(env, ACTIONS[:3]), straight)
    env.restore(snapshot)  # a snapshot survives being restored
    assert_same(run(env, ACTIONS[:3]), straight)


def test_snapshot_keeps_shared_references() -> None:
    env = InterjectHighwayEnv()
    env.reset(seed=8)
    env.restore(env.snapshot())
    assert env.vehicle is env.road.vehicles[0]
    assert env.road.np_random is env.np_random
    assert all(vehicle.road is env.road for vehicle in env.road.vehicles)


def test_snapshot_from_another_env_is_refused() -> None:
    first, second = InterjectHighwayEnv(), InterjectHighwayEnv()
    first.reset(seed=1)
    second.reset(seed=1)
    with pytest.raises(SnapshotError):
        second.restore(first.snapshot())


def test_previews_render_each_option_and_leave_the_env_untouched() -> None:
    env = InterjectHighwayEnv(render_mode="rgb_array", record_traffic=True)
    env.reset(seed=5)
    env.step(IDLE)
    before = traffic_state(env.road)
    records = (env.frames, env.substeps, env.traffic)
    left, slower = env.preview(LANE_LEFT), env.preview(SLOWER, policy_steps=2)
    assert len(left.frames) == 15 and len(slower.frames) == 30 and len(slower.substeps) == 30
    assert not np.array_equal(left.frames[-1], slower.frames[14])
    assert left.substeps[-1].y != slower.substeps[14].y or left.substeps[-1].speed != slower.substeps[14].speed
    assert np.array_equal(traffic_state(env.road), before)
    assert (env.frames, env.substeps, env.traffic) == records
    assert env.time == 1 and env.steps == 15 and not env.capture_frames
    # the preview of an option is what executing it does
    _, reward, *_ = env.step(LANE_LEFT)
    assert reward == left.reward and env.substeps == left.substeps


def test_preview_stops_at_a_crash() -> None:
    env = InterjectHighwayEnv()
    env.reset(seed=5)
    env.vehicle.position[0] = env.road.vehicles[1].position[0] - 6.0
    env.vehicle.position[1] = env.road.vehicles[1].position[1]
    crash = env.preview(FASTER, policy_steps=3)
    assert crash.crashed and len(crash.substeps) == 15


def replay_digest(seed: int, actions: list[int]) -> dict[str, str]:
    """sha256 of the frames and of the full traffic of every sub-step of a replayed episode."""
    env = InterjectHighwayEnv(render_mode="rgb_array", capture_frames=True, record_traffic=True)
    env.reset(seed=seed)
    frames, traffic = hashlib.sha256(), hashlib.sha256()
    for action in actions:
        env.step(action)
        for frame in env.frames:
            frames.update(frame.tobytes())
        for state in env.traffic:
            traffic.update(state.tobytes())
    return {"frames": frames.hexdigest(), "traffic": traffic.hexdigest(), "task": env.task.model_dump_json()}


def test_replay_from_seed_and_actions_is_bit_identical() -> None:
    env = InterjectHighwayEnv(record_traffic=True)
    env.reset(seed=21)
    original = run(env, ACTIONS)
    task = env.task
    replay(env, 21, [])
    assert env.task == task
    assert_same(run(env, ACTIONS), original)
    obs, _ = replay(env, 21, ACTIONS[:2])
    assert np.array_equal(obs, original[1][0]) and env.time == 2


def test_replay_is_bit_identical_across_processes() -> None:
    here = replay_digest(13, ACTIONS[:3])
    code = (
        "import json; from tests.envs.test_snapshot import replay_digest; "
        f"print(json.dumps(replay_digest(13, {ACTIONS[:3]!r})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300, cwd=REPO_ROOT
    )
    there = json.loads(result.stdout.strip().splitlines()[-1])
    assert there == here
