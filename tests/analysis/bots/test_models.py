"""The bots' models: personas from stated preferences, the Boltzmann choice over outcomes, the Likert model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.bots.bot import _attention_answer
from analysis.bots.choice import Outcome, outcome_utility
from analysis.bots.client import PROTOCOL_VERSION, parse_frame
from analysis.bots.likert import EpisodeLog, Question, latent_scores, likert_answer, rate_block
from analysis.bots.persona import Persona, draw_persona
from analysis.teacher import Teacher
from backend.envs.tasks import StatedPreferences, task_from_preferences
from backend.server.ws.messages import PROTOCOL_VERSION as SERVER_PROTOCOL_VERSION
from backend.server.ws.messages import FrameHeader, FrameKind

LANE_BOT = Persona(preferred_lane=1, preferred_speed_m_s=25.0, priority="lane", gender="female")
SPEED_BOT = Persona(preferred_lane=1, preferred_speed_m_s=25.0, priority="speed", gender="male")


def test_personas_are_seeded_within_the_survey_ranges_and_map_to_the_stated_task():
    drawn = [draw_persona(np.random.default_rng([3, index])) for index in range(200)]
    assert drawn[:5] == [draw_persona(np.random.default_rng([3, index])) for index in range(5)]
    assert {p.preferred_lane for p in drawn} == {0, 1, 2, 3}
    assert {p.priority for p in drawn} == {"lane", "speed"}
    assert all(20.0 <= p.preferred_speed_m_s <= 30.0 for p in drawn)
    stated = StatedPreferences(preferred_lane=1, preferred_speed=25.0, priority="lane")
    assert LANE_BOT.task == task_from_preferences(stated)


def test_the_utility_is_the_literal_reward_parts_the_outcome_determines():
    task = LANE_BOT.task  # prior v2: lane weight 1, speed weight 0.325, tolerance 7 m/s, desired 25 m/s
    outcome = Outcome(lane=3, speed_m_s=28.5, crashed=False)
    expected = 1.0 * (1 - abs(3 - 1) / 3) + 0.325 * max(0.0, 1 - abs(28.5 - 25.0) / 7.0)
    assert outcome_utility(outcome, task) == pytest.approx(expected, abs=1e-12)
    crashed = Outcome(lane=1, speed_m_s=25.0, crashed=True)
    assert outcome_utility(crashed, task) == pytest.approx(-1 + 1.0 + 0.325, abs=1e-12)


def left_probability(left: Outcome, right: Outcome, task, beta: float) -> float:
    """A bot's probability of answering "left" (a perfect outcome teacher at ``beta``)."""
    return Teacher(beta=beta).probability_first(outcome_utility(left, task), outcome_utility(right, task))


def test_the_boltzmann_choice_follows_eq_1_and_the_stated_priority():
    in_lane_slow = Outcome(lane=1, speed_m_s=20.0, crashed=False)
    off_lane_fast = Outcome(lane=3, speed_m_s=25.0, crashed=False)  # two lanes off: more than 5 m/s for a lane bot
    beta = 10.0
    for persona in (LANE_BOT, SPEED_BOT):
        diff = outcome_utility(in_lane_slow, persona.task) - outcome_utility(off_lane_fast, persona.task)
        assert left_probability(in_lane_slow, off_lane_fast, persona.task, beta) == pytest.approx(
            1 / (1 + math.exp(-beta * diff))
        )
    assert left_probability(in_lane_slow, off_lane_fast, LANE_BOT.task, beta) > 0.5  # lane matters more
    assert left_probability(in_lane_slow, off_lane_fast, SPEED_BOT.task, beta) < 0.5  # speed matters more
    assert left_probability(in_lane_slow, in_lane_slow, LANE_BOT.task, beta) == 0.5
    crash = Outcome(lane=1, speed_m_s=25.0, crashed=True)
    assert left_probability(crash, off_lane_fast, LANE_BOT.task, 50.0) < 1e-6  # nobody rational picks a crash


def _episode(lanes: list[int], speeds: list[float], questions: list[Question]) -> EpisodeLog:
    return EpisodeLog(lanes=lanes, speeds_m_s=speeds, questions=questions, simulated_s=float(len(lanes)))


def test_likert_latents_follow_adherence_repetition_and_reasonable_options():
    calm = Outcome(1, 25.0, False)
    other = Outcome(2, 25.0, False)
    good = _episode([1] * 10, [25.0] * 10, [Question(2, frozenset({"idle", "lane_left"}), calm, other)])
    bad = _episode([3] * 10, [20.0] * 10, [Question(s, frozenset({"idle", "faster"}), calm, calm) for s in range(6)])
    happy, unhappy = latent_scores([good], LANE_BOT), latent_scores([bad], LANE_BOT)
    assert happy["drove_well"] == pytest.approx(1.0)
    assert unhappy["drove_well"] == pytest.approx(0.75 * 0 + 0.25 * (1 - 5 / 7))
    assert happy["reasonable_options"] == 1.0 and unhappy["reasonable_options"] == 0.0  # identical options
    assert unhappy["important_points"] == pytest.approx(1 - 0.6 * 5 / 6 - 0.4 * 1.0)  # 36 questions a minute
    assert happy["important_points"] == pytest.approx(1 - 0.4 * 6 / 12)  # 6 a minute, none repeated
    assert latent_scores([bad, good], LANE_BOT)["adapted_well"] == happy["adapted_well"]  # the last drive counts
    assert set(latent_scores([EpisodeLog()], LANE_BOT).values()) == {0.5, 0.75, 1.0}


def test_likert_answers_are_noisy_seeded_and_clipped():
    rng = np.random.default_rng(1)
    answers = [likert_answer(0.5, 7, rng) for _ in range(3000)]
    assert set(answers) <= set(range(1, 8)) and np.mean(answers) == pytest.approx(4.0, abs=0.1)
    top = [likert_answer(1.0, 7, np.random.default_rng(k)) for k in range(400)]
    assert set(top) <= {5, 6, 7} and np.mean(top) > 6.4
    assert {likert_answer(0.0, 5, np.random.default_rng(k)) for k in range(400)} <= {1, 2, 3}
    items = [("drove_well", 7), ("something_else", 7)]
    episode = _episode([1] * 4, [25.0] * 4, [])
    first = rate_block(items, [episode], LANE_BOT, np.random.default_rng(5))
    assert first == rate_block(items, [episode], LANE_BOT, np.random.default_rng(5))
    assert list(first) == ["drove_well", "something_else"]


def test_the_attention_check_answer_is_the_quoted_label():
    assert _attention_answer("please select 'Somewhat agree' for this statement.", 7) == 5
    assert _attention_answer("Pick 'Agree'.", 7) == 6
    assert _attention_answer("Pick “Strongly disagree”.", 7) == 1
    assert _attention_answer("No label here.", 7) == 4


def test_the_bots_speak_the_servers_stream_protocol():
    assert PROTOCOL_VERSION == SERVER_PROTOCOL_VERSION
    frame = parse_frame(FrameHeader(FrameKind.PREVIEW_RIGHT, 3, 17, 2).pack(b"png"))
    assert (frame.kind, frame.index, frame.step, frame.sub) == (2, 3, 17, 2)
