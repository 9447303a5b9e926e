"""Metrics on hand-built databases with answers worked out by hand."""

from __future__ import annotations

import math
import zipfile

import pandas as pd
import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from analysis.data import StudyDataError, load_study
from analysis.metrics import (
    MixedPriorsError,
    participant_metrics,
    repetitive_count,
    repetitive_steps,
    study_prior,
)
from backend.envs.highway import RewardFeatures
from backend.envs.tasks import PRIORS
from backend.server.db.base import utcnow
from backend.server.db.models import Study
from backend.server.export import export_bundle
from tests.analysis.factories import EpisodeSpec, ParticipantSpec, build_database

ORDER = ["ours", "uncertainty", "random"]

# Step features, scored below by hand under each participant's stated task (task_from_preferences): speed
# priority gives lane 0.075, speed 0.5; lane priority lane 0.3, speed 0.2; both: tolerance 7 m/s, lane-change
# and acceleration-change penalties 0.1, following distance 30 m; collision and following weigh -1. The
# normalized reward is (sum - low) / (high - low) x on_road with low = -2.2 and high = the two positive weights.
AT_PREFERENCE = RewardFeatures(0.0, 3, 25.0, math.inf, 0.0, 0.0, 1.0)
ONE_LANE_OFF_SLOW_CLOSE = RewardFeatures(0.0, 2, 18.0, 15.0, 1.0, 0.0, 1.0)
OFF_ROAD_CRASH = RewardFeatures(1.0, 3, 25.0, math.inf, 0.0, 0.0, 0.0)
TWO_LANES_OFF_FAST_ACCELERATING = RewardFeatures(0.0, 3, 28.0, 60.0, 0.0, 1.0, 1.0)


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
                steps=[AT_PREFERENCE, ONE_LANE_OFF_SLOW_CLOSE],
            ),
            EpisodeSpec(
                "ours", 0, 1, frames=[(2, 25.0, False), (2, 27.0, True)], query_decisions=[], steps=[OFF_ROAD_CRASH]
            ),
            # uncertainty: asks (3,4) at steps 2, 3 (reused, not shown) and 4 -> 2 repetitive, 2 shown
            EpisodeSpec(
                "uncertainty",
                1,
                0,
                frames=[(0, 22.0, False)],
                query_decisions=[(2, 0, 3, 4, True), (3, 0, 3, 4, False), (4, 0, 4, 3, True)],
            ),
            # a practice episode and an abandoned one never count
            EpisodeSpec(
                "random",
                2,
                0,
                frames=[(0, 40.0, True)],
                practice=True,
                query_decisions=[(0, 0, 0, 1, True)],
                steps=[OFF_ROAD_CRASH],
            ),
            EpisodeSpec("random", 2, 1, frames=[(0, 40.0, True)], status="abandoned", steps=[OFF_ROAD_CRASH]),
            EpisodeSpec(
                "random",
                2,
                2,
                frames=[(1, 24.0, False)],
                query_decisions=[(0, 0, 0, 2, True), (0, 1, 1, 2, True)],
                steps=[AT_PREFERENCE],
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
            EpisodeSpec(
                "ours",
                1,
                0,
                frames=[(1, 20.0, False), (1, 21.0, False), (0, 22.0, False), (2, 23.0, False)],
                steps=[TWO_LANES_OFF_FAST_ACCELERATING],
            )
        ],
    )


@pytest.fixture
def metrics(tmp_path) -> pd.DataFrame:
    """The study run with a network of task prior v1 (the hand-scored returns below use v1's weights)."""
    url = build_database(tmp_path / "study.sqlite3", [speed_person(), lane_person()], task_prior="v1")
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


def test_return_under_the_stated_preferences(metrics):
    # speed person (lane 3, 25 m/s): at the preference 0.075 + 0.5 = high -> 1; one lane off (0.075 x 2/3),
    # 7 m/s slow (speed part 0), 15 m ahead (-1 x 0.5), a lane change (-0.1): -0.55 -> 1.65 / 2.775; off the
    # road: 0. Ours: episodes (1 + 1.65 / 2.775) and 0; random: 1 (practice and abandoned excluded).
    assert value(metrics, "p-speed", "ours", "return_stated") == pytest.approx((1 + 1.65 / 2.775) / 2)
    assert value(metrics, "p-speed", "random", "return_stated") == pytest.approx(1.0)
    # no step features stored for the uncertainty episode: no return
    assert metrics[(metrics.condition == "uncertainty") & (metrics.metric == "return_stated")].empty
    # lane person (lane 1, 28 m/s): two lanes off (0.3 / 3), at speed (0.2), 60 m ahead (0), a command change
    # (-0.1): 0.2 -> (0.2 + 2.2) / 2.7
    assert value(metrics, "p-lane", "ours", "return_stated") == pytest.approx(2.4 / 2.7)


def test_stated_preferences_are_scored_under_the_prior_the_study_ran_with(tmp_path):
    def lane_return(task_prior: str | None) -> float:
        url = build_database(tmp_path / f"{task_prior}.sqlite3", [lane_person()], task_prior=task_prior)
        return value(participant_metrics(load_study(url)), "p-lane", "ours", "return_stated")

    # v2's lane priority: lane weight 1, speed weight 0.325; the same step as above (two lanes off, at speed,
    # a command change) is 1 / 3 + 0.325 - 0.1 on [-2.2, 1.325]
    assert lane_return("v2") == pytest.approx((1 / 3 + 0.325 - 0.1 + 2.2) / 3.525)
    assert lane_return(None) == lane_return("v1") == pytest.approx(2.4 / 2.7)  # before episodes recorded it
    assert study_prior(load_study(build_database(tmp_path / "old.sqlite3", [], task_prior=None))) is PRIORS["v1"]


def test_a_study_over_networks_of_different_priors_is_refused(tmp_path):
    url = build_database(tmp_path / "mixed.sqlite3", [speed_person(), lane_person()], task_prior="v2")
    with sa.create_engine(url).begin() as connection:
        connection.execute(sa.text("UPDATE episodes SET task_prior = 'v1' WHERE id = (SELECT MIN(id) FROM episodes)"))
    with pytest.raises(MixedPriorsError, match=r"v1.*v2"):
        participant_metrics(load_study(url))


def test_the_export_gives_the_metrics_the_database_does(tmp_path):
    url = build_database(tmp_path / "study.sqlite3", [speed_person(), lane_person()])
    engine = sa.create_engine(url)
    with Session(engine) as session:
        study = session.scalars(sa.select(Study)).one()
        bundle = export_bundle(session, study, utcnow())
    engine.dispose()
    (tmp_path / "export.zip").write_bytes(bundle)
    from_export = load_study(tmp_path / "export.zip")
    steps = from_export["step_features"]
    assert len(steps) == 7 and steps["gap_m"].isna().sum() == 5  # no car ahead: an empty gap
    expected = participant_metrics(load_study(url))
    pd.testing.assert_frame_equal(participant_metrics(from_export), expected)

    folder = tmp_path / "older"  # an export from before step_features existed
    with zipfile.ZipFile(tmp_path / "export.zip") as archive:
        archive.extractall(folder)
    (folder / "csv" / "step_features.csv").unlink()
    (folder / "parquet" / "step_features.parquet").unlink()
    older = participant_metrics(load_study(folder))
    assert older[older.metric == "return_stated"].empty
    pd.testing.assert_frame_equal(older, expected[expected.metric != "return_stated"].reset_index(drop=True))


def test_unknown_study_and_bad_source(tmp_path):
    url = build_database(tmp_path / "s.sqlite3", [lane_person()])
    with pytest.raises(StudyDataError, match="no study"):
        load_study(url, "other")
    with pytest.raises(StudyDataError):
        load_study(tmp_path / "missing")


@pytest.mark.parametrize(
    ("asked", "expected"),
    [
        ([], 0),
        ([(0, 1, 2), (1, 2, 1)], 1),  # unordered: (2, 1) repeats (1, 2)
        ([(0, 1, 2), (2, 1, 2)], 0),  # step 1 asked nothing: not consecutive decision steps
        ([(0, 1, 2), (0, 0, 3), (1, 1, 2), (2, 3, 0)], 0),  # step 1 repeats step 0's first, not its last pair
        ([(0, 1, 2), (1, 1, 2), (1, 0, 4), (2, 0, 4), (3, 0, 4)], 3),
    ],
)
def test_repetitive_steps_compare_each_steps_first_question_with_the_previous_steps_last(
    asked: list[tuple[int, int, int]], expected: int
) -> None:
    assert repetitive_steps(asked) == expected
