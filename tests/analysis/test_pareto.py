"""Pareto frontiers and the dominance check used on every sweep."""

from __future__ import annotations

import math

import pytest

from analysis.pareto import SweepPoint, dominance_violations, frontier, frontier_score_at, plot_frontiers


def point(queries: float, score: float, se: float = 0.0, method: str = "evoi") -> SweepPoint:
    return SweepPoint(method, 0.0, queries, score, se, 10)


def test_frontier_keeps_only_non_dominated_points():
    points = [point(1, 0.2), point(2, 0.1), point(3, 0.5), point(3, 0.4), point(4, 0.45), point(5, 0.9)]
    assert [(p.mean_queries, p.mean_score) for p in frontier(points)] == [(1, 0.2), (3, 0.5), (5, 0.9)]


def test_frontier_interpolates_between_points_and_is_flat_after_the_last():
    points = [point(1, 0.2, 0.02), point(3, 0.6, 0.04)]
    score, se = frontier_score_at(points, 2.0)
    assert score == pytest.approx(0.4)
    assert se == pytest.approx(math.hypot(0.01, 0.02))
    assert frontier_score_at(points, 10.0) == (0.6, 0.04)
    assert frontier_score_at(points, 0.5)[0] == -math.inf


def test_dominance_violations_respect_one_standard_error():
    ours = [point(0, 0.1, 0.01), point(4, 0.5, 0.01)]
    close = [point(2, 0.31, 0.01, "random")]  # frontier 0.30, within one combined SE
    far = [point(2, 0.40, 0.01, "random")]
    assert dominance_violations(ours, close) == []
    assert len(dominance_violations(ours, far)) == 1


def test_plot_writes_a_png(tmp_path):
    points = [point(0, 0.1, 0.01), point(2, 0.5, 0.02), point(1, 0.2, 0.02, "random")]
    out = tmp_path / "plot.png"
    plot_frontiers(points, out, title="test")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dominance_can_be_limited_to_our_query_range():
    ours = [point(0, 0.1, 0.01), point(4, 0.5, 0.01)]
    beyond = [point(9, 0.9, 0.01, "uncertainty")]
    assert len(dominance_violations(ours, beyond)) == 1
    assert dominance_violations(ours, beyond, within_our_range=True) == []
