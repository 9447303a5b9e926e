"""The worker-side episode: deterministic decisions, exact replay, answers and previews."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from backend.envs.frames import decode
from backend.envs.highway import RewardFeatures, task_reward
from backend.envs.tasks import default_task
from backend.server.episodes.sim import EpisodeSim, ReplayMismatchError
from backend.server.episodes.spec import STEP_FRAMES, EpisodeSpec, StoredDecision
from backend.server.ws.messages import FrameHeader, FrameKind
from tests.devmodel import development_network
from tests.server.episodes.offline import drive_offline, run_offline

NETWORK = development_network()


def spec(**changes: object) -> EpisodeSpec:
    base = EpisodeSpec(
        seed=3,
        stream_key=11,
        duration_s=5,
        method="random",
        parameter=0.4,
        beta=10.0,
        repeat_rule="exclude",
        hypotheses_seed=0,
        hypotheses_count=40,
        render=False,
    )
    return dataclasses.replace(base, **changes)


def test_an_episode_is_a_function_of_its_spec_and_answers():
    _, history_a, rows_a = run_offline(spec(), NETWORK)
    _, history_b, rows_b = run_offline(spec(), NETWORK)
    assert history_a == history_b
    assert rows_a == rows_b
    assert len(rows_a) == 5 * STEP_FRAMES
    assert [row.frame_index for row in rows_a] == list(range(5 * STEP_FRAMES))
    assert any(d.kind == "query" for d in history_a)
    _, history_c, _ = run_offline(spec(stream_key=12), NETWORK)
    _, history_d, _ = run_offline(spec(), NETWORK, choose=max)
    assert history_c != history_a or history_d != history_a  # the answers and the stream key matter


@pytest.mark.parametrize("cut", [1, 2, 4, 6])
def test_replay_of_a_prefix_then_continuing_equals_the_uninterrupted_run(cut: int):
    _, history, steps = drive_offline(spec(), NETWORK)
    rows = [row for step in steps for row in step.rows]
    resumed = EpisodeSim(spec(), NETWORK)
    resume = resumed.replay(history[:cut])
    assert resume.rows == rows[: len(resume.rows)]
    assert resume.features == [step.features for step in steps[: len(resume.features)]]
    assert len(resume.rows) == STEP_FRAMES * len(resume.features)
    continued = resume.rows
    while resumed.ended is None:
        decision = resumed.decide(previews=False)
        if decision.kind == "query":
            resumed.answer(min(decision.pair))
            continue
        continued += resumed.execute(decision.action, frames=False).rows
    assert continued == rows


def test_each_step_carries_the_reward_features_the_env_reports():
    sim = EpisodeSim(spec(), NETWORK)
    reported: list[tuple[float, RewardFeatures]] = []
    env_step = sim.env.step

    def step(action: int):
        obs, reward, terminated, truncated, info = env_step(action)
        reported.append((reward, info["features"]))
        return obs, reward, terminated, truncated, info

    sim.env.step = step
    steps = []
    while sim.ended is None:
        decision = sim.decide(previews=False)
        if decision.kind == "query":
            sim.answer(min(decision.pair))
            continue
        steps.append(sim.execute(decision.action, frames=False))
    assert [out.features.step_index for out in steps] == list(range(5))
    for out, (reward, features) in zip(steps, reported, strict=True):
        row = out.features
        assert (row.gap_m is None) == math.isinf(features.gap)
        recorded = RewardFeatures(
            collision=row.collision,
            lane=row.lane,
            forward_speed=row.forward_speed_m_s,
            gap=math.inf if row.gap_m is None else row.gap_m,
            lane_change=row.lane_change,
            acceleration_change=row.acceleration_change,
            on_road=row.on_road,
        )
        assert recorded == features
        assert task_reward(recorded, default_task()) == reward  # what the env paid, under the env's task
    assert any(row.gap_m is not None for row in (out.features for out in steps))


def test_replay_stops_before_an_open_query_and_asks_it_again():
    _, history, _ = run_offline(spec(), NETWORK)
    index = next(k for k, d in enumerate(history) if d.kind == "query")
    open_query = dataclasses.replace(history[index], chosen_action=None)
    sim = EpisodeSim(spec(), NETWORK)
    sim.replay([*history[:index], open_query])
    again = sim.decide(previews=False)
    assert (again.step, again.sub, again.pair) == (open_query.step, open_query.sub, open_query.pair)


def test_replay_refuses_a_history_the_model_does_not_reproduce():
    _, history, _ = run_offline(spec(), NETWORK)
    index = next(k for k, d in enumerate(history) if d.kind == "act")
    forged = dataclasses.replace(history[index], action=(history[index].action + 1) % 5)
    with pytest.raises(ReplayMismatchError):
        EpisodeSim(spec(), NETWORK).replay([*history[:index], forged])
    with pytest.raises(ReplayMismatchError):
        EpisodeSim(spec(), NETWORK).replay([dataclasses.replace(history[0], step=1)])


def test_a_query_carries_the_posterior_of_each_answer_and_both_sides_occur():
    sides = set()
    for key in range(8):
        sim = EpisodeSim(spec(stream_key=key, parameter=1.0), NETWORK)
        decision = sim.decide(previews=False)
        assert decision.kind == "query"
        assert {decision.left_action, decision.right_action} == set(decision.pair)
        sides.add(decision.left_action == decision.pair[0])
        assert np.isclose(sum(decision.belief_before), 1.0)
        chosen = decision.pair[1]
        sim.answer(chosen)
        assert sim.agent.belief.posterior().tolist() == decision.belief_after[chosen]
        assert decision.belief_after[decision.pair[0]] != decision.belief_after[chosen]
    assert sides == {True, False}


def test_the_block_belief_is_the_prior_of_the_next_episode():
    _, _, _ = run_offline(spec(), NETWORK)
    belief = tuple(np.random.default_rng(0).dirichlet(np.ones(40)))
    sim = EpisodeSim(spec(initial_belief=belief), NETWORK)
    assert np.allclose(sim.agent.belief.posterior(), belief)


def test_timeout_acts_on_the_current_belief_and_replays():
    sim = EpisodeSim(spec(parameter=1.0), NETWORK)
    query = sim.decide(previews=False)
    forced = sim.timeout()
    assert (forced.kind, forced.step, forced.sub) == ("act", 0, 1)
    assert forced.action == query.action
    history = [
        StoredDecision(0, 0, "query", query.action, query.pair, timed_out=True),
        StoredDecision(0, 1, "act", forced.action),
    ]
    resume = EpisodeSim(spec(parameter=1.0), NETWORK).replay(history)
    assert (resume.step, resume.sub, len(resume.rows)) == (1, 0, STEP_FRAMES)


def test_live_frames_and_previews_are_encoded_pictures():
    sim = EpisodeSim(spec(parameter=1.0, render=True), NETWORK)
    decision = sim.decide()
    assert set(decision.previews) == set(decision.pair)
    assert all(len(clip) == STEP_FRAMES for clip in decision.previews.values())
    width, height = sim.frame_size
    assert decode(decision.previews[decision.pair[0]][0]).shape == (height, width, 3)
    sim.answer(decision.pair[0])
    while (decision := sim.decide()).kind == "query":
        sim.answer(decision.pair[0])
    out = sim.execute(decision.action)
    assert len(out.frames) == STEP_FRAMES
    header, image = FrameHeader.unpack(FrameHeader(FrameKind.LIVE, 14, out.step).pack(out.frames[-1]))
    assert (header.kind, header.index, header.step) == (FrameKind.LIVE, 14, 0)
    assert decode(image).shape == (height, width, 3)


def test_each_option_outcome_is_where_executing_that_option_leaves_the_car():
    decision = EpisodeSim(spec(parameter=1.0), NETWORK).decide()
    assert decision.kind == "query"
    assert set(decision.outcomes) == set(decision.pair)
    for action in decision.pair:
        executed = EpisodeSim(spec(parameter=1.0), NETWORK)
        executed.decide(previews=False)
        last = executed.execute(action, frames=False).rows[-1]
        outcome = decision.outcomes[action]
        assert (outcome.lane, outcome.speed_m_s, outcome.crashed) == (last.lane_index, last.speed_m_s, last.crashed)
    assert EpisodeSim(spec(parameter=1.0), NETWORK).decide(previews=False).outcomes == {}


def test_a_decision_carries_the_ego_state_it_starts_from():
    sim = EpisodeSim(spec(parameter=0.0), NETWORK)
    first = sim.decide()
    assert first.ego.speed_m_s == sim.env.unwrapped.vehicle.speed
    rows = sim.execute(first.action, frames=False).rows
    assert all(row.on_road for row in rows)
    second = sim.decide()
    assert (second.ego.speed_m_s, second.ego.lane) == (rows[-1].speed_m_s, rows[-1].lane_index)
    resume = EpisodeSim(spec(parameter=0.0), NETWORK).replay([StoredDecision(0, 0, "act", first.action)])
    assert resume.ego == second.ego


def test_the_protocols_safety_filter_saves_a_crashing_drive_and_replays_exactly():
    """Seed 2 crashes the development network's car; with the filter it drives to the end, and a replay from the
    stored decisions (the filtered actions) rebuilds it sample for sample."""
    plain = spec(seed=2, duration_s=10, parameter=0.3)
    filtered = dataclasses.replace(plain, safety_steps=2)
    sim, _, _ = run_offline(plain, NETWORK)
    assert sim.ended == "crashed"
    sim, history, rows = run_offline(filtered, NETWORK)
    assert sim.ended == "time_up"
    assert len(rows) == 10 * STEP_FRAMES
    resume = EpisodeSim(filtered, NETWORK).replay(history)
    assert resume.rows == rows
