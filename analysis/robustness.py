"""Does EVOI's advantage survive an imperfect person? Each method at its equal-budget setting, answered by
teachers of other rationality and with mistakes, on the same drives.

The paper's simulated experts are exactly the robot's model of them (Boltzmann, beta 10, on the robot's own
Q-functions). Here every study condition keeps the parameter its protocol was calibrated to (about the same
number of questions per drive for every method), and the simulated participants (persona tasks, answering by
the previews' outcomes; :mod:`analysis.teacher`) have beta at 1/2, 1 and 2 times the robot's and mistake
rates 0, 0.1 and 0.2. Every (method, teacher) cell drives the same participants on the same blocks and
traffic (common random numbers; the teacher's answers also share their draws), so cells differ only by the
method and the teacher. The never-asking agent (Random at p = 0) is the reference: its drives do not depend
on the teacher.

Columns of :func:`robustness_table` (one row per method and teacher):

| column | meaning |
|---|---|
| ``method``, ``param`` | the condition's method and calibrated parameter |
| ``teacher_beta``, ``beta_ratio`` | the teacher's rationality, and as a multiple of the robot's |
| ``mistake`` | the teacher's mistake rate |
| ``drives``, ``participants`` | simulated drives (participants x block size), and participants |
| ``queries`` | mean questions per drive |
| ``score`` | mean return under the participant's stated task |
| ``gain``, ``gain_low``, ``gain_high`` | mean paired score gain over never asking and its 95% BCa bootstrap CI |
| ``lane_adherence``, ``lane_low``, ``lane_high`` | share of 15 Hz sub-steps in the preferred lane (lane-first), CI |
| ``speed_nonadherence``, ``speed_low``, ``speed_high`` | relative speed gap (speed-first), CI |
| ``crash_rate``, ``crash_low``, ``crash_high`` | share of drives that crashed and its 95% Wilson interval |

Every bootstrap interval resamples whole participants (:func:`clustered_mean_ci`): a participant's drives
share the belief carried across the block. The Wilson crash interval counts drives.

:func:`method_differences` compares EVOI with each baseline directly, drive against paired drive: with
common random numbers that difference is far narrower than the two levels' intervals.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.compare import crash_interval
from analysis.stats import bootstrap_interval
from analysis.sweeps.driving import NEVER_QUERY, DrivingPoint, DrivingSweepConfig, run_driving_points
from analysis.teacher import Teacher
from backend.compute import Compute

BETA_RATIOS = (0.5, 1.0, 2.0)
MISTAKES = (0.0, 0.1, 0.2)
BOOTSTRAP_RESAMPLES = 4000


@dataclass(frozen=True)
class Condition:
    """A study condition at its calibrated parameter."""

    method: str
    param: float


def teacher_grid(robot_beta: float, beta_ratios=BETA_RATIOS, mistakes=MISTAKES) -> list[Teacher]:
    """Outcome teachers at each beta ratio and mistake rate (the study's answer model)."""
    return [Teacher("outcome", beta=robot_beta * ratio, mistake=m) for ratio in beta_ratios for m in mistakes]


def robustness_jobs(
    simulation: DrivingSweepConfig, conditions: list[Condition], teachers: list[Teacher]
) -> list[tuple[DrivingSweepConfig, str, float]]:
    """The never-asking reference first, then every (condition, teacher) cell on the same drives."""
    method, param = NEVER_QUERY
    jobs = [(simulation, method, param)]
    for teacher in teachers:
        config = dataclasses.replace(simulation, teacher=teacher)
        jobs += [(config, c.method, c.param) for c in conditions]
    return jobs


def clustered_mean_ci(
    values: np.ndarray, clusters: np.ndarray, rng: np.random.Generator, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float, float]:
    """Mean over drives and its 95% BCa bootstrap interval resampling whole clusters (participants), the
    interval of every claim of the analysis (:func:`analysis.stats.bootstrap_interval`).

    A participant's drives share a belief carried across the block, so they are not independent: resampling
    participants, not drives, keeps that dependence in the interval. One drive per cluster is the plain drive
    bootstrap."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return np.nan, np.nan, np.nan
    mean = float(values.mean())
    labels, members = np.unique(clusters, return_inverse=True)
    if labels.size < 2:
        return mean, mean, mean
    sums = np.bincount(members, weights=values)
    counts = np.bincount(members).astype(float)

    def resampled_mean(indices: np.ndarray) -> np.ndarray:
        return np.array([sums[indices].sum() / counts[indices].sum()])

    low, high = bootstrap_interval(resampled_mean, labels.size, rng, resamples)
    return mean, float(low[0]), float(high[0])


def cell_row(
    point: DrivingPoint,
    reference: DrivingPoint,
    teacher: Teacher | None,
    simulation: DrivingSweepConfig,
    rng: np.random.Generator,
) -> dict:
    """One row of the table (``teacher`` None: the never-asking reference); intervals resample participants."""
    episodes = point.episodes
    participant = np.arange(len(episodes)) // simulation.block_size
    gains = np.array([a.score - b.score for a, b in zip(episodes, reference.episodes, strict=True)])
    gain, low, high = clustered_mean_ci(gains, participant, rng)
    crashes = sum(e.crashed for e in episodes)
    crash_low, crash_high = crash_interval(crashes, len(episodes))
    lane_drives = np.array([e.priority == "lane" for e in episodes])
    speed_drives = np.array([e.priority == "speed" for e in episodes])
    lane = clustered_mean_ci(np.array([e.lane_adherence for e in episodes])[lane_drives], participant[lane_drives], rng)
    speed = clustered_mean_ci(
        np.array([e.speed_nonadherence for e in episodes])[speed_drives], participant[speed_drives], rng
    )
    return {
        "method": point.point.method if teacher is not None else "never",
        "param": point.point.param,
        "teacher_beta": teacher.beta if teacher is not None else np.nan,
        "beta_ratio": teacher.beta / simulation.beta if teacher is not None else np.nan,
        "mistake": teacher.mistake if teacher is not None else np.nan,
        "drives": len(episodes),
        "participants": int(participant[-1]) + 1 if len(episodes) else 0,
        "queries": point.point.mean_queries,
        "score": point.point.mean_score,
        "gain": gain,
        "gain_low": low,
        "gain_high": high,
        "lane_adherence": lane[0],
        "lane_low": lane[1],
        "lane_high": lane[2],
        "speed_nonadherence": speed[0],
        "speed_low": speed[1],
        "speed_high": speed[2],
        "crash_rate": crashes / len(episodes),
        "crash_low": crash_low,
        "crash_high": crash_high,
    }


@dataclass(frozen=True)
class Grid:
    """The grid's drives: the never-asking reference, then each (teacher, point) cell in job order."""

    simulation: DrivingSweepConfig
    reference: DrivingPoint
    cells: tuple[tuple[Teacher, DrivingPoint], ...]


def run_grid(
    simulation: DrivingSweepConfig,
    conditions: list[Condition],
    teachers: list[Teacher],
    compute: Compute | None = None,
) -> Grid:
    """Drive every cell (module docstring) on ``compute``'s engine."""
    jobs = robustness_jobs(simulation, conditions, teachers)
    points = run_driving_points(jobs, compute, desc="robustness cells")
    cells = tuple((config.teacher, point) for (config, _, _), point in zip(jobs[1:], points[1:], strict=True))
    return Grid(simulation, points[0], cells)


def robustness_table(grid: Grid, seed: int = 0) -> pd.DataFrame:
    """One row per cell (module docstring), the reference first; bootstrap draws from ``seed``."""
    rng = np.random.default_rng(seed)
    rows = [cell_row(grid.reference, grid.reference, None, grid.simulation, rng)]
    rows += [cell_row(point, grid.reference, teacher, grid.simulation, rng) for teacher, point in grid.cells]
    return pd.DataFrame(rows)


#: the measures :func:`method_differences` compares: (column, the drives it is measured on)
DIFFERENCE_MEASURES = (("score", ""), ("lane_adherence", "lane"), ("speed_nonadherence", "speed"))


def method_differences(grid: Grid, versus: str = "evoi", seed: int = 0) -> pd.DataFrame:
    """``versus`` minus every other method and never asking, per teacher, on the same drives (paired, with the
    95% BCa interval resampling participants): score over all drives, lane adherence over lane-first
    participants', speed non-adherence over speed-first ones' (there, below zero favours ``versus``).

    Columns: ``teacher_beta``, ``beta_ratio``, ``mistake``, ``method`` (``versus``), ``baseline``,
    ``measure``, ``difference``, ``low``, ``high``, ``participants``. The cells share their participants and
    traffic, so a paired difference is much narrower than the two levels' intervals suggest.
    """
    rng = np.random.default_rng(seed)
    participant = np.arange(len(grid.reference.episodes)) // grid.simulation.block_size
    rows = []
    teachers = list(dict.fromkeys(teacher for teacher, _ in grid.cells))
    for teacher in teachers:
        points = {point.point.method: point for t, point in grid.cells if t == teacher}
        if versus not in points:
            raise ValueError(f"no {versus!r} cell for {teacher}")
        baselines = [(m, p) for m, p in points.items() if m != versus] + [("never", grid.reference)]
        for baseline, other in baselines:
            for measure, priority in DIFFERENCE_MEASURES:
                drives = [i for i, e in enumerate(other.episodes) if not priority or e.priority == priority]
                ours = np.array([getattr(points[versus].episodes[i], measure) for i in drives])
                theirs = np.array([getattr(other.episodes[i], measure) for i in drives])
                difference, low, high = clustered_mean_ci(ours - theirs, participant[drives], rng)
                rows.append(
                    {
                        "teacher_beta": teacher.beta,
                        "beta_ratio": teacher.beta / grid.simulation.beta,
                        "mistake": teacher.mistake,
                        "method": versus,
                        "baseline": baseline,
                        "measure": measure,
                        "difference": difference,
                        "low": low,
                        "high": high,
                        "participants": len(set(participant[drives].tolist())),
                    }
                )
    return pd.DataFrame(rows)


#: the plot's rows of panels: (measure, its interval's columns, y label)
PLOT_ROWS = (
    ("gain", "gain_low", "gain_high", "score gain over never asking (95% CI)"),
    ("lane_adherence", "lane_low", "lane_high", "lane adherence, lane-first (95% CI)"),
)


def plot_robustness(table: pd.DataFrame, out: Path) -> Path:
    """Gain over never asking and lane adherence (with their CIs) against the teacher's mistake rate, one
    column of panels per beta ratio; the grey line is never asking."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    never = table[table["method"] == "never"].iloc[0]
    cells = table[table["method"] != "never"]
    ratios = sorted(cells["beta_ratio"].unique())
    figure, axes = plt.subplots(
        len(PLOT_ROWS), len(ratios), figsize=(4.2 * len(ratios), 3.4 * len(PLOT_ROWS)), sharey="row", squeeze=False
    )
    for row, (measure, low, high, label) in zip(axes, PLOT_ROWS, strict=True):
        for ax, ratio in zip(row, ratios, strict=True):
            by_method = list(cells[cells["beta_ratio"] == ratio].groupby("method"))
            offsets = np.linspace(-0.01, 0.01, len(by_method))
            for offset, (method, rows) in zip(offsets, by_method, strict=True):
                rows = rows.sort_values("mistake")
                errors = [rows[measure] - rows[low], rows[high] - rows[measure]]
                ax.errorbar(rows["mistake"] + offset, rows[measure], yerr=errors, marker="o", capsize=3, label=method)
            ax.axhline(never[measure], color="grey", linewidth=0.8)
            ax.set_title(f"teacher beta = {ratio:g} x robot's")
            ax.set_xlabel("teacher's mistake rate")
        row[0].set_ylabel(label)
    axes[0][0].legend()
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=120)
    plt.close(figure)
    return out
