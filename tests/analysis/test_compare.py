"""Matched-budget comparisons and known-task gap shares (analysis.compare) on tables whose answers are known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.compare import (
    Curves,
    compare,
    crash_rates,
    episodes_path,
    pool_episodes,
    read_episodes,
    reference_jobs,
    score_at,
    write_comparison,
    write_episodes,
)
from analysis.pareto import EpisodeRow, SweepPoint
from analysis.sweeps.gridworld import GridSweepConfig, run_points
from backend.compute import Compute


def table(points: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """A per-episode table from (method, param) -> (queries per episode, scores per episode)."""
    rows = []
    for (method, param), (queries, scores) in points.items():
        rows += [(method, param, k, q, s) for k, (q, s) in enumerate(zip(queries, scores, strict=True))]
    return pd.DataFrame(rows, columns=["method", "param", "episode", "queries", "score"])


def planted(gain: float, n: int = 120, seed: int = 0) -> pd.DataFrame:
    """Never asking scores ~0, knowing the task 1; EVOI and Random each ask 4 questions (one point each, plus a
    point at 8), EVOI scoring ``gain`` more than Random on every episode, on top of shared noise."""
    rng = np.random.default_rng(seed)
    base = rng.normal(0.0, 0.3, n)
    four, eight = np.full(n, 4), np.full(n, 8)
    return table(
        {
            ("random", 0.0): (np.zeros(n), base),
            ("known", 0.0): (np.zeros(n), base + 1.0),
            ("random", 0.2): (four, base + 0.2 + rng.normal(0, 0.05, n)),
            ("random", 0.4): (eight, base + 0.4 + rng.normal(0, 0.05, n)),
            ("evoi", 0.01): (eight, base + 0.4 + gain + rng.normal(0, 0.05, n)),
            ("evoi", 0.1): (four, base + 0.2 + gain + rng.normal(0, 0.05, n)),
        }
    )


def test_the_curve_starts_at_never_asking_and_joins_the_points_by_their_mean_questions() -> None:
    queries, scores = np.array([4.0, 2.0]), np.array([0.8, 0.5])
    assert score_at(queries, scores, 0.1, 0.0) == pytest.approx(0.1)
    assert score_at(queries, scores, 0.1, 1.0) == pytest.approx(0.3)  # halfway from (0, 0.1) to (2, 0.5)
    assert score_at(queries, scores, 0.1, 3.0) == pytest.approx(0.65)
    assert score_at(queries, scores, 0.1, 9.0) == pytest.approx(0.8)  # stays at the last point


def test_a_planted_gain_is_found_and_its_interval_covers_it() -> None:
    scores, differences = compare(planted(0.15), budgets=[4.0, 8.0], resamples=1000)
    for row in differences.itertuples():
        assert row.baseline == "random"
        assert row.low < 0.15 < row.high
        assert row.low > 0.0
    at_four = scores[(scores["budget"] == 4.0)].set_index("method")
    never, known = (scores[scores["method"] == name]["score"].item() for name in ("never", "known"))
    assert at_four.loc["evoi", "gap_share"] == pytest.approx((at_four.loc["evoi", "score"] - never) / (known - never))
    assert at_four.loc["evoi", "gap_low"] < at_four.loc["evoi", "gap_share"] < at_four.loc["evoi", "gap_high"]


def test_no_gain_gives_an_interval_around_zero() -> None:
    _, differences = compare(planted(0.0), budgets=[4.0, 8.0], resamples=1000)
    assert (differences["low"] < 0).all() and (differences["high"] > 0).all()


def test_matched_budgets_compare_between_a_methods_points() -> None:
    """At 6 questions both curves are halfway between their 4- and 8-question points."""
    data = planted(0.15)
    _, differences = compare(data, budgets=[6.0], resamples=200)
    means = data.groupby(["method", "param"])["score"].mean()
    expected = (means["evoi", 0.1] + means["evoi", 0.01]) / 2 - (means["random", 0.2] + means["random", 0.4]) / 2
    assert differences["difference"].item() == pytest.approx(expected)


def test_a_point_missing_episodes_or_a_missing_reference_is_refused() -> None:
    data = planted(0.1)
    with pytest.raises(ValueError, match="does not cover"):
        Curves.from_table(data.drop(index=data.index[-1]))
    with pytest.raises(ValueError, match="known"):
        Curves.from_table(data[data["method"] != "known"])


def test_crash_rates_carry_wilson_intervals() -> None:
    data = planted(0.1, n=50)
    data["crashed"] = (data["episode"] < 5) & (data["method"] == "evoi")
    crashes = crash_rates(data).set_index(["method", "param"])
    assert crashes.loc[("evoi", 0.1), "crash_rate"] == pytest.approx(0.1)
    assert crashes.loc[("evoi", 0.1), "crash_low"] < 0.1 < crashes.loc[("evoi", 0.1), "crash_high"]
    assert crashes.loc[("random", 0.0), "crash_low"] == 0.0 < crashes.loc[("random", 0.0), "crash_high"]


def test_a_real_sweep_writes_its_episodes_with_both_references(tmp_path: Path) -> None:
    """GridWorld on the rooms map: the robot that knows the goal reaches it every time (argmax expert) and
    never asks; never asking is the grid's p = 0; the comparison runs end to end on the written table."""
    config = GridSweepConfig(map_name="rooms", episodes=30, expert="argmax", beta=50.0)
    grid = [("evoi", 1e-3), ("evoi", 1e-2), ("uncertainty", 1e-2), ("random", 0.2)]
    jobs = [(config, method, param) for method, param in grid]
    references = reference_jobs(config, grid)
    assert [(m, p) for _, m, p in references] == [("random", 0.0), ("known", 0.0)]
    points = run_points(jobs + references, Compute(workers=1))
    out = write_episodes(points, episodes_path(tmp_path / "rooms.csv"))
    assert out.name == "rooms_episodes.csv"
    data = read_episodes(out)
    known = data[data["method"] == "known"]
    assert (known["score"] == 1.0).all() and (known["queries"] == 0).all()
    assert "crashed" not in data.columns
    summary = write_comparison(data, tmp_path / "compare", budgets=[1.0])
    assert "| 1 | evoi |" in summary
    assert {p.name for p in (tmp_path / "compare").iterdir()} == {"compare.csv", "differences.csv", "summary.md"}


def test_episode_rows_round_trip_with_crashes(tmp_path: Path) -> None:
    rows = (EpisodeRow(0, 2, 1.5, True), EpisodeRow(1, 0, 2.5, False))
    point = SweepPoint("evoi", 0.1, 1.0, 2.0, 0.5, 2, rows)
    data = read_episodes(write_episodes([point], tmp_path / "x_episodes.csv"))
    assert data["crashed"].tolist() == [True, False]
    assert data["score"].tolist() == [1.5, 2.5]


def test_pooled_tables_number_each_runs_episodes_after_the_last():
    first = pd.DataFrame({"method": ["evoi", "evoi"], "param": [1.0, 1.0], "episode": [0, 1], "queries": [1, 2]})
    second = first.assign(queries=[3, 4])
    pooled = pool_episodes([first, second])
    assert pooled["episode"].tolist() == [0, 1, 2, 3]
    assert pooled["queries"].tolist() == [1, 2, 3, 4]
