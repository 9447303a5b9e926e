"""Metrics on hand-built databases with answers worked out by hand."""

from __future__ import annotations

import dataclasses
import io
import math
import zipfile

import pandas as pd
import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from analysis.data import StudyDataError, load_study
from analysis.metrics import (
    EPISODE_METRIC_COLUMNS,
    MixedPriorsError,
    by_position,
    episode_metrics,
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


def test_an_export_from_before_the_scenario_order_reads_as_driven_in_the_listed_order(tmp_path):
    url = build_database(tmp_path / "study.sqlite3", [speed_person(), lane_person()])
    engine = sa.create_engine(url)
    with Session(engine) as session:
        bundle = export_bundle(session, session.scalars(sa.select(Study)).one(), utcnow())
    engine.dispose()
    folder = tmp_path / "older"
    with zipfile.ZipFile(io.BytesIO(bundle)) as archive:
        archive.extractall(folder)
    for name, column in (("episodes", "scenario_index"), ("participants", "scenario_order_index")):
        (folder / "parquet" / f"{name}.parquet").unlink()
        table = pd.read_csv(folder / "csv" / f"{name}.csv")
        table.drop(columns=[column]).to_csv(folder / "csv" / f"{name}.csv", index=False)
    older = load_study(folder)
    assert "scenario_index" in older["episodes"] and "scenario_order_index" in older["participants"]
    assert older["episodes"]["scenario_index"].tolist() == older["episodes"]["episode_index"].tolist()
    assert set(older["participants"]["scenario_order_index"]) == {0}
    pd.testing.assert_frame_equal(episode_metrics(older), episode_metrics(load_study(url)))


def _reordered(person: ParticipantSpec, scenarios: dict[tuple[str, int], int]) -> ParticipantSpec:
    """``person`` with the drives at (condition, position) given scenarios (seed = 10 + scenario)."""
    episodes = []
    for episode in person.episodes:
        scenario = scenarios.get((episode.condition, episode.episode_index), episode.episode_index)
        episodes.append(dataclasses.replace(episode, scenario_index=scenario, seed=10 + scenario))
    return dataclasses.replace(person, episodes=episodes)


def drive_value(drives: pd.DataFrame, participant: str, condition: str, position: int, metric: str) -> float:
    rows = drives[
        (drives.participant == participant)
        & (drives.condition == condition)
        & (drives.position == position)
        & (drives.metric == metric)
    ]
    assert len(rows) == 1, rows
    return float(rows["value"].iloc[0])


def test_episode_metrics_are_each_drives_measures_with_its_position_and_scenario(tmp_path):
    people = [_reordered(speed_person(), {("ours", 0): 1, ("ours", 1): 0}), lane_person()]
    url = build_database(tmp_path / "study.sqlite3", people, task_prior="v1")
    drives = episode_metrics(load_study(url))
    assert tuple(drives.columns) == EPISODE_METRIC_COLUMNS
    ours = drives[(drives.participant == "p-speed") & (drives.condition == "ours")]
    assert sorted(set(zip(ours.position, ours.scenario_index, ours.seed, strict=True))) == [(1, 1, 11), (2, 0, 10)]
    # worked out per drive as in the tests above: speeds 20, 30 -> 0 %; 25, 27 -> 4 %
    assert drive_value(drives, "p-speed", "ours", 1, "queries") == 2
    assert drive_value(drives, "p-speed", "ours", 1, "repetitive") == 1
    assert drive_value(drives, "p-speed", "ours", 1, "crash_rate") == 0
    assert drive_value(drives, "p-speed", "ours", 1, "speed_non_adherence_percent") == pytest.approx(0.0)
    assert drive_value(drives, "p-speed", "ours", 1, "return_stated") == pytest.approx(1 + 1.65 / 2.775)
    assert drive_value(drives, "p-speed", "ours", 2, "queries") == 0
    assert drive_value(drives, "p-speed", "ours", 2, "crash_rate") == 1
    assert drive_value(drives, "p-speed", "ours", 2, "speed_non_adherence_percent") == pytest.approx(4.0)
    assert drive_value(drives, "p-speed", "ours", 2, "return_stated") == pytest.approx(0.0)
    assert drive_value(drives, "p-speed", "uncertainty", 1, "speed_non_adherence_percent") == pytest.approx(12.0)
    assert drive_value(drives, "p-lane", "ours", 1, "lane_adherence") == pytest.approx(0.5)
    assert drive_value(drives, "p-lane", "ours", 1, "return_stated") == pytest.approx(2.4 / 2.7)
    random = drives[(drives.participant == "p-speed") & (drives.condition == "random")]
    assert set(random.position) == {3}  # the practice and the abandoned drive never count
    assert not drives["synthetic"].any() and set(drives["protocol_sha256"]) == {"ab" * 32}
    # the per-episode measures average to the participant's
    metrics = participant_metrics(load_study(url))
    for metric in ("queries", "repetitive", "crash_rate", "return_stated"):
        means = drives[drives.metric == metric].groupby(["participant", "condition"])["value"].mean()
        pooled = metrics[metrics.metric == metric].set_index(["participant", "condition"])["value"]
        pd.testing.assert_series_equal(means.sort_index(), pooled.sort_index(), check_names=False)


def test_by_position_is_the_mean_and_se_over_participants_of_each_position(tmp_path):
    """Three participants drive scenarios 0 and 1 of one block in both orders; the first drive asks more."""
    people = []
    for k, (first, second) in enumerate([(0, 1), (1, 0), (0, 1)]):
        asked = [[(s, 0, 0, 1, True) for s in range(3 + k)], [(0, 0, 0, 1, True)] * (k % 2)]
        episodes = [
            EpisodeSpec("ours", 0, position, frames=[(1, 25.0, False)], query_decisions=asked[position])
            for position in range(2)
        ]
        person = ParticipantSpec(f"p{k}", "lane", 1, 25.0, ["ours"], episodes=episodes)
        people.append(_reordered(person, {("ours", 0): first, ("ours", 1): second}))
    drives = episode_metrics(load_study(build_database(tmp_path / "study.sqlite3", people)))
    table = by_position(drives)
    assert list(table.columns) == ["condition", "position", "metric", "n", "mean", "se"]
    queries = table[table.metric == "queries"].set_index("position")
    assert queries.loc[1, "n"] == 3 and queries.loc[1, "mean"] == pytest.approx(4.0)  # 3, 4, 5 questions
    assert queries.loc[1, "se"] == pytest.approx(1.0 / math.sqrt(3))  # sd 1 over 3
    assert queries.loc[2, "mean"] == pytest.approx(1 / 3)  # 0, 1, 0
    by_scenario = by_position(drives, by="seed")
    queries = by_scenario[by_scenario.metric == "queries"].set_index("seed")
    assert queries.loc[10, "mean"] == pytest.approx((3 + 1 + 5) / 3)  # p0 and p2 first, p1 second
    assert queries.loc[11, "mean"] == pytest.approx((0 + 4 + 0) / 3)
    assert queries.loc[10, "n"] == queries.loc[11, "n"] == 3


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
