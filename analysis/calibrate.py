"""Find each method's parameter so that it asks a target number of queries per episode (by simulation).

The paper tuned its methods "to ask similar numbers of questions"; thresholds depend on the scale of the
Q-functions, so they must be found again for every Q-library. Queries per episode fall monotonically as the
EVOI threshold c or the Uncertainty threshold rises and grow with Random's p, so a bisection (in log space
for the thresholds) on the simulated mean finds the parameter. Every evaluation runs the same episodes
(common random numbers of :mod:`analysis.sweeps.driving`), which keeps the simulated curve monotone in
practice and the result reproducible.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from analysis.sweeps.driving import DrivingPoint, DrivingSweepConfig, run_driving_point
from backend.compute import Compute, run_jobs

#: search brackets per method: (low, high, log-scale search)
BRACKETS: dict[str, tuple[float, float, bool]] = {
    "evoi": (1e-6, 10.0, True),
    "uncertainty": (1e-6, 100.0, True),
    "random": (0.0, 1.0, False),
}


@dataclass(frozen=True)
class CalibrationResult:
    """The chosen parameter, its simulated mean queries, every (parameter, queries) tried, and the chosen
    parameter's mean queries at each drive position of a block (one entry for blocks of one)."""

    method: str
    parameter: float
    mean_queries: float
    tried: list[tuple[float, float]] = field(default_factory=list)
    by_position: tuple[float, ...] = ()


def queries_by_position(point: DrivingPoint, block_size: int) -> tuple[float, ...]:
    """Mean queries of a simulated point's drives at each position of their blocks (1st drive, 2nd, ...)."""
    queries = np.array([episode.queries for episode in point.episodes], dtype=float)
    return tuple(float(queries[position::block_size].mean()) for position in range(block_size))


def check_bracket(method: str, bracket: tuple[float, float]) -> None:
    """Refuse a search range that is empty or leaves the method's own range (a clear error, not a bisection
    that silently returns an endpoint)."""
    low, high, _ = BRACKETS[method]
    if not low <= bracket[0] < bracket[1] <= high:
        limits = f"{low:g} <= low < high <= {high:g}"
        raise ValueError(f"{method}: bracket {bracket[0]:g},{bracket[1]:g} must satisfy {limits}")


def bisect_parameter(
    queries_at: Callable[[float], float],
    method: str,
    target: float,
    iterations: int = 10,
    tolerance: float = 0.0,
    bracket: tuple[float, float] | None = None,
) -> CalibrationResult:
    """Bisection on ``queries_at`` (mean queries per episode as a function of the parameter) for ``target``.

    Stops after ``iterations`` evaluations, or earlier at the first one within ``tolerance`` queries of the
    target (curves can be steep: Uncertainty's count jumps where its variance crosses the threshold at many
    states at once, and a fixed number of steps may stop on either side of the jump). ``bracket`` narrows the
    method's search range, which saves the evaluations that a recalibration near a known value would spend
    far from it; it must lie inside the method's range.
    """
    low, high, log_scale = BRACKETS[method]
    if bracket is not None:
        check_bracket(method, bracket)
        low, high = bracket
    increasing = method == "random"
    tried: list[tuple[float, float]] = []

    def midpoint(a: float, b: float) -> float:
        return math.sqrt(a * b) if log_scale else (a + b) / 2

    for _ in range(iterations):
        middle = midpoint(low, high)
        value = queries_at(middle)
        tried.append((middle, value))
        if abs(value - target) <= tolerance:
            break
        asks_too_much = value > target
        if asks_too_much == increasing:
            high = middle
        else:
            low = middle
    best = min(tried, key=lambda item: (abs(item[1] - target), item[0]))
    return CalibrationResult(method, best[0], best[1], tried)


def calibrate_condition(
    method: str,
    beta: float,
    target: float,
    simulation: DrivingSweepConfig,
    iterations: int = 10,
    tolerance: float = 0.0,
    bracket: tuple[float, float] | None = None,
) -> CalibrationResult:
    """Calibrate one condition by simulated participants (the robot's model with the condition's beta; the
    simulation's teacher answers)."""
    config = dataclasses.replace(simulation, beta=beta)
    points: dict[float, DrivingPoint] = {}

    def queries_at(parameter: float) -> float:
        points[parameter] = run_driving_point(config, method, parameter)
        queries = points[parameter].point.mean_queries
        # each evaluation simulates every participant's block (minutes): say where the search stands
        print(f"{method}: tried {parameter:.6g} -> {queries:.2f} queries per drive", file=sys.stderr, flush=True)
        return queries

    result = bisect_parameter(queries_at, method, target, iterations, tolerance, bracket)
    by_position = queries_by_position(points[result.parameter], config.block_size)
    return dataclasses.replace(result, by_position=by_position)


CalibrationJob = tuple[str, float, float, DrivingSweepConfig, int, float, tuple[float, float] | None]
"""(method, beta, target queries, simulation, iterations, tolerance, bracket): one condition's calibration."""


def _calibrate_job(job: CalibrationJob) -> CalibrationResult:
    return calibrate_condition(*job)


def calibrate_conditions(jobs: list[CalibrationJob], compute: Compute | None = None) -> list[CalibrationResult]:
    """Every condition's calibration, conditions in parallel worker processes (0: one per core), in job order."""
    return run_jobs(_calibrate_job, jobs, compute, desc="calibration")


@dataclass(frozen=True)
class StudyCondition:
    """What calibration needs of a protocol's condition (the CLI reads it from the protocol; the analysis
    package does not import the server)."""

    id: str
    method: str
    beta: float
    seeds: tuple[int, ...]
    """The condition's episode seeds, as listed."""
    index: int = 0
    """The condition's index in the protocol (scenario orders are keyed by it)."""


def calibrate_study(
    conditions: list[StudyCondition],
    simulation: DrivingSweepConfig,
    target: float,
    iterations: int,
    tolerance: float,
    block_size: int,
    compute: Compute | None = None,
    bracket: tuple[float, float] | None = None,
) -> list[CalibrationResult]:
    """Calibrate a study's conditions to ``target`` queries per drive (``tolerance``: a fraction of it).

    With ``block_size > 1``, each of the simulation's ``episodes`` participants drives a condition's whole
    block on its seeds with the belief carried from drive to drive, as the study does; with 1, drive by drive
    from the prior. ``simulation`` gives the library, the network, the teacher and the scenario order.
    ``bracket`` narrows every condition's search range (see :func:`bisect_parameter`).
    """
    for condition in conditions:
        if bracket is not None:
            check_bracket(condition.method, bracket)

    def condition_simulation(condition: StudyCondition) -> DrivingSweepConfig:
        if block_size == 1:
            return simulation
        return dataclasses.replace(
            simulation,
            episodes=simulation.episodes * block_size,
            block_size=block_size,
            scenario_seeds=condition.seeds,
            condition_index=condition.index,
        )

    jobs = [
        (c.method, c.beta, target, condition_simulation(c), iterations, tolerance * target, bracket) for c in conditions
    ]
    return calibrate_conditions(jobs, compute)
