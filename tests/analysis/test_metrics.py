"""Metrics on hand-built databases with answers worked out by hand."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis.data import StudyDataError, load_study
from analysis.metrics import participant_metrics, repetitive_count
from tests.analysis.factories import EpisodeSpec, ParticipantSpec, build_database

ORDER = ["ours", "uncertainty", "random"]


def speed_person() -> ParticipantSpec:
    return ParticipantSpec(
        "p-speed",
        priority="speed",
        preferred_lane=3,
        preferred_speed=25.0,
        order=ORDER,
        likert={"ours": {"important_points": 6, "drove_well": 5}, "random": {"important_points": 2}},
        episodes=[
            # ours: speeds 20, 30, 25, 27 -> mean 25.5 -> 2 %; asks (0,1) at steps 0 and 1 -> 1 repetitive
            EpisodeSpec(
                "ours",
                0,
                0,
                frames=[(3, 20.0, False), (3, 30.0, False)],
                query_decisions=[(0, 0, 0, 1, True), (1, 0, 1, 0, True)],
            ),
            EpisodeSpec("ours", 0, 1, frames=[(2, 25.0, False), (2, 27.0, True)], query_decisions=[]),
            # uncertainty: asks (3,4) at steps 2, 3 (reused, not shown) and 4 -> 2 repetitive, 2 shown
            EpisodeSpec(
                "uncertainty",
                1,
                0,
                frames=[(0, 22.0, False)],
                query_decisions=[(2, 0, 3, 4, True), (3, 0, 3, 4, False), (4, 0, 4, 3, True)],
            ),
            # a practice episode and an abandoned one never count
            EpisodeSpec("random", 2, 0, frames=[(0, 40.0, True)], practice=True, query_decisions=[(0, 0, 0, 1, True)]),
            EpisodeSpec("random", 2, 1, frames=[(0, 40.0, True)], status="abandoned"),
            EpisodeSpec(
                "random", 2, 2, frames=[(1, 24.0, False)], query_decisions=[(0, 0, 0, 2, True), (0, 1, 1, 2, True)]
            ),
        ],
    )


def lane_person() -> ParticipantSpec:
    return ParticipantSpec(
        "p-lane",
        priority="lane",
        preferred_lane=1,
        preferred_speed=28.0,
        order=["random", "ours", "uncertainty"],
        episodes=[
            EpisodeSpec("ours", 1, 0, frames=[(1, 20.0, False), (1, 21.0, False), (0, 22.0, False), (2, 23.0, False)])
        ],
    )


@pytest.fixture
def metrics(tmp_path) -> pd.DataFrame:
    url = build_database(tmp_path / "study.sqlite3", [speed_person(), lane_person()])
    return participant_metrics(load_study(url))


def value(metrics: pd.DataFrame, participant: str, condition: str, metric: str) -> float:
    rows = metrics[(metrics.participant == participant) & (metrics.condition == condition) & (metrics.metric == metric)]
    assert len(rows) == 1, rows
    return float(rows["value"].iloc[0])


def test_speed_non_adherence_only_for_speed_first_participants(metrics):
    assert value(metrics, "p-speed", "ours", "speed_non_adherence_percent") == pytest.approx(100 * 0.5 / 25)
    assert value(metrics, "p-speed", "uncertainty", "speed_non_adherence_percent") == pytest.approx(100 * 3 / 25)
    assert value(metrics, "p-speed", "random", "speed_non_adherence_percent") == pytest.approx(100 * 1 / 25)
    assert metrics[(metrics.participant == "p-lane") & (metrics.metric == "speed_non_adherence_percent")].empty


def test_lane_adherence_only_for_lane_first_participants(metrics):
    assert value(metrics, "p-lane", "ours", "lane_adherence") == pytest.approx(0.5)
    assert metrics[(metrics.participant == "p-speed") & (metrics.metric == "lane_adherence")].empty


def test_queries_count_shown_questions_per_episode(metrics):
    assert value(metrics, "p-speed", "ours", "queries") == pytest.approx(1.0)  # 2 shown over 2 episodes
    assert value(metrics, "p-speed", "uncertainty", "queries") == pytest.approx(2.0)
    assert value(metrics, "p-speed", "random", "queries") == pytest.approx(2.0)  # practice and abandoned excluded


def test_repetitive_questions_count_across_reused_answers(metrics):
    assert value(metrics, "p-speed", "ours", "repetitive") == pytest.approx(0.5)  # 1 over 2 episodes
    assert value(metrics, "p-speed", "uncertainty", "repetitive") == pytest.approx(2.0)
    assert value(metrics, "p-speed", "random", "repetitive") == pytest.approx(0.0)  # two pairs at one step


def test_repetitive_count_compares_first_pair_with_previous_steps_last_pair():
    decisions = pd.DataFrame(
        [(0, 0, 0, 1), (0, 1, 2, 3), (1, 0, 3, 2), (3, 0, 3, 2)],
        columns=["step_index", "sub_index", "query_a", "query_b"],
    )
    assert repetitive_count(decisions) == 1  # step 1 repeats step 0's last pair; step 3 does not follow step 2


def test_crash_rate_and_likert(metrics):
    assert value(metrics, "p-speed", "ours", "crash_rate") == pytest.approx(0.5)
    assert value(metrics, "p-speed", "ours", "important_points") == 6
    assert value(metrics, "p-speed", "random", "important_points") == 2
    assert value(metrics, "p-speed", "ours", "drove_well") == 5
    assert set(metrics["protocol_sha256"]) == {"ab" * 32}


def test_unknown_study_and_bad_source(tmp_path):
    url = build_database(tmp_path / "s.sqlite3", [lane_person()])
    with pytest.raises(StudyDataError, match="no study"):
        load_study(url, "other")
    with pytest.raises(StudyDataError):
        load_study(tmp_path / "missing")
