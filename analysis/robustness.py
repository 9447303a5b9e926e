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
| ``drives`` | simulated drives (participants x block size) |
| ``queries`` | mean questions per drive |
| ``score`` | mean return under the participant's stated task |
| ``gain``, ``gain_low``, ``gain_high`` | mean paired score gain over never asking and its 95% BCa bootstrap CI |
| ``lane_adherence`` | mean share of 15 Hz sub-steps in the preferred lane, lane-priority participants |
| ``speed_nonadherence`` | mean relative speed gap, speed-priority participants |
| ``crash_rate``, ``crash_low``, ``crash_high`` | share of drives that crashed and its 95% Wilson interval |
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


def paired_gain_ci(
    gains: np.ndarray, rng: np.random.Generator, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float, float]:
    """Mean of the drive-by-drive gains and its 95% BCa bootstrap interval (drives resampled), the interval
    of every claim of the analysis (:func:`analysis.stats.bootstrap_interval`)."""
    mean = float(np.mean(gains))
    if len(gains) < 2:
        return mean, mean, mean

    def resampled_mean(indices: np.ndarray) -> np.ndarray:
        return np.array([gains[indices].mean()])

    low, high = bootstrap_interval(resampled_mean, len(gains), rng, resamples)
    return mean, float(low[0]), float(high[0])


def cell_row(point: DrivingPoint, reference: DrivingPoint, teacher: Teacher | None, robot_beta: float, rng) -> dict:
    """One row of the table (``teacher`` None: the never-asking reference)."""
    episodes = point.episodes
    gains = np.array([a.score - b.score for a, b in zip(episodes, reference.episodes, strict=True)])
    gain, low, high = paired_gain_ci(gains, rng)
    crashes = sum(e.crashed for e in episodes)
    crash_low, crash_high = crash_interval(crashes, len(episodes))
    lane = [e.lane_adherence for e in episodes if e.priority == "lane"]
    speed = [e.speed_nonadherence for e in episodes if e.priority == "speed"]
    return {
        "method": point.point.method if teacher is not None else "never",
        "param": point.point.param,
        "teacher_beta": teacher.beta if teacher is not None else np.nan,
        "beta_ratio": teacher.beta / robot_beta if teacher is not None else np.nan,
        "mistake": teacher.mistake if teacher is not None else np.nan,
        "drives": len(episodes),
        "queries": point.point.mean_queries,
        "score": point.point.mean_score,
        "gain": gain,
        "gain_low": low,
        "gain_high": high,
        "lane_adherence": float(np.mean(lane)) if lane else np.nan,
        "speed_nonadherence": float(np.mean(speed)) if speed else np.nan,
        "crash_rate": crashes / len(episodes),
        "crash_low": crash_low,
        "crash_high": crash_high,
    }


def robustness_table(
    simulation: DrivingSweepConfig,
    conditions: list[Condition],
    teachers: list[Teacher],
    seed: int = 0,
    compute: Compute | None = None,
) -> pd.DataFrame:
    """Run every cell and tabulate it (module docstring); bootstrap draws from ``seed``."""
    jobs = robustness_jobs(simulation, conditions, teachers)
    points = run_driving_points(jobs, compute, desc="robustness cells")
    reference, cells = points[0], points[1:]
    rng = np.random.default_rng(seed)
    rows = [cell_row(reference, reference, None, simulation.beta, rng)]
    for (config, _, _), point in zip(jobs[1:], cells, strict=True):
        rows.append(cell_row(point, reference, config.teacher, simulation.beta, rng))
    return pd.DataFrame(rows)


def plot_robustness(table: pd.DataFrame, out: Path) -> Path:
    """Gain over never asking (with its CI) against the teacher's mistake rate, one panel per beta ratio."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = table[table["method"] != "never"]
    ratios = sorted(cells["beta_ratio"].unique())
    figure, axes = plt.subplots(1, len(ratios), figsize=(4.2 * len(ratios), 3.6), sharey=True, squeeze=False)
    for ax, ratio in zip(axes[0], ratios, strict=True):
        by_method = list(cells[cells["beta_ratio"] == ratio].groupby("method"))
        offsets = np.linspace(-0.01, 0.01, len(by_method))
        for offset, (method, rows) in zip(offsets, by_method, strict=True):
            rows = rows.sort_values("mistake")
            errors = [rows["gain"] - rows["gain_low"], rows["gain_high"] - rows["gain"]]
            ax.errorbar(rows["mistake"] + offset, rows["gain"], yerr=errors, marker="o", capsize=3, label=method)
        ax.axhline(0.0, color="grey", linewidth=0.8)
        ax.set_title(f"teacher beta = {ratio:g} x robot's")
        ax.set_xlabel("teacher's mistake rate")
    axes[0][0].set_ylabel("score gain over never asking (95% CI)")
    axes[0][0].legend()
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=120)
    plt.close(figure)
    return out
