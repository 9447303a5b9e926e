"""The simulated people: B-Pref's imperfections change the answers exactly as documented, and the people model
can answer a sweep but never serve as the robot's library."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.bots.choice import Outcome, outcome_utility
from analysis.teacher import ResponseTime, Teacher, parse_teacher
from backend.envs.tasks import DEFAULT_PRIOR, StatedPreferences, task_from_preferences
from models.artifacts import ArtifactError
from models.driving.artifact import WrongRoleError, load_network, read_manifest
from tests.devmodel import export_development_network

TASK = task_from_preferences(StatedPreferences(preferred_lane=1, preferred_speed=25.0, priority="lane"), DEFAULT_PRIOR)


def test_a_perfect_teacher_is_the_paper_boltzmann_model():
    teacher = Teacher(beta=10.0)
    # Eq. 1 by hand: 1 / (1 + exp(-10 * (0.3 - 0.1)))
    assert teacher.probability_first(0.3, 0.1) == pytest.approx(1 / (1 + math.exp(-2.0)), rel=1e-12)
    assert teacher.probability_first(0.1, 0.1) == 0.5


def test_mistakes_mix_the_answer_with_its_opposite():
    clean, noisy = Teacher(beta=10.0), Teacher(beta=10.0, mistake=0.2)
    p = clean.probability_first(0.3, 0.1)
    assert noisy.probability_first(0.3, 0.1) == pytest.approx(0.8 * p + 0.2 * (1 - p), rel=1e-12)
    assert Teacher(beta=1e9, mistake=1.0).probability_first(1.0, 0.0) == pytest.approx(0.0)  # always the worse


def test_an_indifferent_teacher_flips_a_coin_below_its_threshold():
    teacher = Teacher(beta=10.0, indifference=0.05)
    assert teacher.probability_first(0.53, 0.5) == 0.5
    assert teacher.probability_first(0.6, 0.5) == Teacher(beta=10.0).probability_first(0.6, 0.5)


def test_answers_use_one_draw_so_teachers_share_common_random_numbers():
    draws = np.random.default_rng(3).random(200)
    for teacher in (Teacher(beta=5.0), Teacher(beta=20.0, mistake=0.1)):
        rng = np.random.default_rng(3)
        answers = [teacher.prefers_first(0.3, 0.1, rng) for _ in range(200)]
        assert answers == [bool(u < teacher.probability_first(0.3, 0.1)) for u in draws]


def test_empirical_answer_rates_match_the_model(rng):
    teacher = Teacher(beta=5.0, mistake=0.1)
    answers = np.array([teacher.prefers_first(0.2, 0.0, rng) for _ in range(20_000)])
    expected = teacher.probability_first(0.2, 0.0)
    assert abs(answers.mean() - expected) < 4 * math.sqrt(expected * (1 - expected) / answers.size)


def test_myopia_weighs_the_end_of_a_clip_more():
    wrong_lane, right_lane = Outcome(lane=3, speed_m_s=25.0, crashed=False), Outcome(1, 25.0, False)
    clip = [wrong_lane, wrong_lane, right_lane]
    end_only = Teacher().clip_utility(clip, TASK)
    assert end_only == outcome_utility(right_lane, TASK)  # today's bots: where the clip ends
    whole = Teacher(myopia=1.0).clip_utility(clip, TASK)
    assert whole == pytest.approx((2 * outcome_utility(wrong_lane, TASK) + outcome_utility(right_lane, TASK)) / 3)
    myopic = Teacher(myopia=0.5).clip_utility(clip, TASK)
    weights = np.array([0.25, 0.5, 1.0])
    values = [outcome_utility(o, TASK) for o in clip]
    assert myopic == pytest.approx(float(weights @ values / weights.sum()))
    assert whole < myopic < end_only


def test_response_times_are_log_normal_above_their_floor(rng):
    times = np.array([ResponseTime(median_s=2.5, sigma=0.5, floor_s=0.3).sample(rng) for _ in range(5000)])
    assert times.min() > 0.3
    assert np.median(times) == pytest.approx(2.5, rel=0.05)
    assert np.std(np.log(times - 0.3)) == pytest.approx(0.5, rel=0.05)


def test_bad_settings_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="mistake"):
        Teacher(mistake=1.5)
    with pytest.raises(ValueError, match="outcome teachers only"):
        Teacher(answer_model="people_q", myopia=0.9)
    with pytest.raises(ValueError, match="answer model"):
        parse_teacher("model=oracle")
    with pytest.raises(ValueError, match="key=value"):
        parse_teacher("beta")
    with pytest.raises(ValueError, match="key=value"):
        parse_teacher("temperature=3")


def test_the_cli_text_names_every_setting():
    teacher = parse_teacher("model=people_q, beta=5, mistake=0.1, indifference=0.01, rt_median=3")
    assert teacher == Teacher("people_q", 5.0, 0.1, None, 0.01, ResponseTime(median_s=3.0))
    assert parse_teacher("") == Teacher()
    assert teacher.describe() == "people_q, beta 5, mistakes 0.1, indifference 0.01"


def test_the_people_model_is_refused_as_the_robots_library(tmp_path):
    people = export_development_network(tmp_path / "people", seed=4, role="people")
    assert read_manifest(people, "people")["role"] == "people"
    assert load_network(people, "people").task_dim == load_network(export_development_network(tmp_path / "r")).task_dim
    with pytest.raises(WrongRoleError, match="people network"):
        load_network(people)
    with pytest.raises(ArtifactError):
        read_manifest(people)
    robot = export_development_network(tmp_path / "robot")
    with pytest.raises(WrongRoleError, match="robot network"):
        load_network(robot, "people")


def test_the_server_and_the_sweep_refuse_the_people_model(tmp_path):
    from analysis.sweeps.driving import DrivingSweepConfig, run_driving_point

    people = export_development_network(tmp_path / "people", seed=4, role="people")
    with pytest.raises(WrongRoleError):
        run_driving_point(DrivingSweepConfig(episodes=1, n_hypotheses=4, duration=2, model_dir=people), "random", 0.0)
    protocol = tmp_path / "p.yaml"
    protocol.write_text(DEMO_PROTOCOL.read_text())
    served = subprocess.run(
        [sys.executable, "-m", "backend.cli", "serve", "--protocol", str(protocol), "--port", "1"],
        env={**_clean_env(), "INTERJECT_MODEL_DIR": str(people), "INTERJECT_VAR_DIR": str(tmp_path / "var")},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert served.returncode != 0
    assert "people network" in served.stderr


def test_a_sweep_can_be_answered_by_the_people_model(tmp_path):
    from analysis.sweeps.driving import DrivingSweepConfig, run_driving_point

    robot = export_development_network(tmp_path / "robot", seed=0)
    people = export_development_network(tmp_path / "people", seed=4, role="people")
    config = DrivingSweepConfig(
        episodes=2, n_hypotheses=8, duration=3, model_dir=robot, people_dir=people, teacher=Teacher("people_q")
    )
    by_people = run_driving_point(config, "random", 1.0)
    by_robot = run_driving_point(dataclasses.replace(config, teacher=Teacher("robot_q")), "random", 1.0)
    assert by_people.point.mean_queries >= 3 and by_robot.point.mean_queries >= 3  # p = 1 asks at every step
    assert by_people == run_driving_point(config, "random", 1.0)  # reproducible
    assert by_people != by_robot  # another network, other answers, another drive


def _clean_env() -> dict[str, str]:
    return {key: value for key, value in os.environ.items() if not key.startswith("INTERJECT_")}


DEMO_PROTOCOL = Path(__file__).resolve().parents[2] / "study_protocols" / "demo.yaml"
