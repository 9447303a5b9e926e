"""Pareto frontiers of score against queries, the dominance check, and their plot."""

from __future__ import annotations

import csv
import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class EpisodeRow:
    """One episode of one sweep point (``crashed`` is None where the task cannot crash)."""

    episode: int
    queries: int
    score: float
    crashed: bool | None = None
    belief_max: float | None = None
    """The largest posterior probability when the episode ended, where the sweep records it (driving)."""
    overrides: int | None = None
    """Actions the safety filter replaced, where a sweep ran one (driving with ``safety_steps``)."""


@dataclass(frozen=True)
class SweepPoint:
    """One (method, parameter) point of a sweep: mean queries per episode and mean score with its SE.

    ``rows`` holds the point's episodes one by one when the sweep ran them (empty when read from a CSV); all
    points of a sweep share their episodes (common random numbers), which :mod:`analysis.compare` pairs.
    """

    method: str
    param: float
    mean_queries: float
    mean_score: float
    se_score: float
    episodes: int
    rows: tuple[EpisodeRow, ...] = field(default=(), compare=False, repr=False)


def read_points(path: Path) -> list[SweepPoint]:
    """Read a sweep CSV (columns method, param, mean_queries, mean_score, se_score, episodes)."""
    with path.open(newline="") as handle:
        return [
            SweepPoint(
                row["method"],
                float(row["param"]),
                float(row["mean_queries"]),
                float(row["mean_score"]),
                float(row["se_score"]),
                int(row["episodes"]),
            )
            for row in csv.DictReader(handle)
        ]


def frontier(points: Iterable[SweepPoint]) -> list[SweepPoint]:
    """The non-dominated points, by increasing queries: each scores higher than every point that asks less."""
    best: list[SweepPoint] = []
    for point in sorted(points, key=lambda p: (p.mean_queries, -p.mean_score)):
        if not best or point.mean_score > best[-1].mean_score:
            best.append(point)
    return best


def frontier_score_at(points: Iterable[SweepPoint], queries: float) -> tuple[float, float]:
    """Score (and SE) of the frontier of ``points`` at ``queries`` queries per episode.

    Between two frontier points the frontier is the straight segment joining them: running the first
    setting in a fraction of the episodes and the second in the rest achieves every point of that segment
    in both mean queries and mean score. Past the last point it stays at the best score; before the first
    point nothing is achievable, which is reported as (-inf, 0).
    """
    front = frontier(points)
    if not front or queries < front[0].mean_queries:
        return -np.inf, 0.0
    for left, right in itertools.pairwise(front):
        if left.mean_queries <= queries <= right.mean_queries:
            span = right.mean_queries - left.mean_queries
            t = 0.0 if span == 0 else (queries - left.mean_queries) / span
            score = (1 - t) * left.mean_score + t * right.mean_score
            se = float(np.hypot((1 - t) * left.se_score, t * right.se_score))
            return float(score), se
    return front[-1].mean_score, front[-1].se_score


@dataclass(frozen=True)
class DominanceViolation:
    """A baseline point that the method's frontier does not match within one standard error."""

    baseline: SweepPoint
    frontier_score: float
    frontier_se: float


def dominance_violations(
    ours: Iterable[SweepPoint],
    baseline: Iterable[SweepPoint],
    tolerance_se: float = 1.0,
    within_our_range: bool = False,
) -> list[DominanceViolation]:
    """Baseline points where our frontier, at the baseline's number of queries, scores lower beyond
    ``tolerance_se`` combined standard errors (our frontier point's SE and the baseline point's SE).

    With ``within_our_range`` only baseline points asking no more than our most-asking point are checked:
    the comparison is then limited to the query budgets our parameter grid reaches.
    """
    ours = list(ours)
    limit = max((p.mean_queries for p in ours), default=-np.inf) if within_our_range else np.inf
    violations = []
    for point in baseline:
        if point.mean_queries > limit:
            continue
        score, se = frontier_score_at(ours, point.mean_queries)
        margin = tolerance_se * float(np.hypot(se, point.se_score))
        if score + margin < point.mean_score:
            violations.append(DominanceViolation(point, score, se))
    return violations


METHOD_STYLE = {
    "evoi": ("Ours (EVOI)", "tab:blue", "o"),
    "uncertainty": ("Uncertainty", "tab:orange", "s"),
    "random": ("Random", "tab:green", "^"),
}


def plot_frontiers(points: list[SweepPoint], path: Path, title: str = "", ax=None):
    """Scatter every point with its SE bar and draw each method's frontier; save to ``path`` as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    own_figure = ax is None
    if own_figure:
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=150)
    for method in dict.fromkeys(p.method for p in points):
        label, color, marker = METHOD_STYLE.get(method, (method, None, "o"))
        mine = [p for p in points if p.method == method]
        ax.errorbar(
            [p.mean_queries for p in mine],
            [p.mean_score for p in mine],
            yerr=[p.se_score for p in mine],
            fmt=marker,
            color=color,
            alpha=0.35,
            markersize=3,
            elinewidth=0.8,
            linestyle="none",
        )
        front = frontier(mine)
        ax.plot([p.mean_queries for p in front], [p.mean_score for p in front], color=color, label=label, linewidth=1.8)
    ax.set_xlabel("queries per episode")
    ax.set_ylabel("score (mean ± SE)")
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    if own_figure:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return ax
