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

from analysis.sweeps.driving import DrivingPoint, DrivingSweepConfig, run_driving_points
from backend.compute import Compute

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


class Bisection:
    """One bisection's state (in log space for the thresholds), advanced one evaluation at a time, so that
    several conditions' searches can share one pool of workers round by round (:func:`calibrate_conditions`).

    It stops after ``iterations`` evaluations, or at the first one within ``tolerance`` queries of the target
    (curves can be steep: Uncertainty's count jumps where its variance crosses the threshold at many states at
    once, and a fixed number of steps may stop on either side of the jump). ``bracket`` narrows the method's
    search range, which saves the evaluations that a recalibration near a known value would spend far from it;
    it must lie inside the method's range.
    """

    def __init__(
        self,
        method: str,
        target: float,
        iterations: int = 10,
        tolerance: float = 0.0,
        bracket: tuple[float, float] | None = None,
    ) -> None:
        self.method, self.target, self.iterations, self.tolerance = method, target, iterations, tolerance
        self.low, self.high, self.log_scale = BRACKETS[method]
        if bracket is not None:
            check_bracket(method, bracket)
            self.low, self.high = bracket
        self.tried: list[tuple[float, float]] = []

    @property
    def done(self) -> bool:
        """Whether the search has used its evaluations or found a value within the tolerance."""
        if len(self.tried) >= self.iterations:
            return True
        return bool(self.tried) and abs(self.tried[-1][1] - self.target) <= self.tolerance

    def next_parameter(self) -> float:
        """The parameter to evaluate next: the middle of the remaining range."""
        if self.log_scale:
            return math.sqrt(self.low * self.high)
        return (self.low + self.high) / 2

    def record(self, parameter: float, queries: float) -> None:
        """The mean queries per episode simulated at ``parameter``: narrow the range to the target's side."""
        self.tried.append((parameter, queries))
        asks_too_much = queries > self.target
        if asks_too_much == (self.method == "random"):  # Random's count grows with p, the thresholds' falls
            self.high = parameter
        else:
            self.low = parameter

    def result(self) -> CalibrationResult:
        """The tried parameter nearest the target (the smaller one on a tie)."""
        best = min(self.tried, key=lambda item: (abs(item[1] - self.target), item[0]))
        return CalibrationResult(self.method, best[0], best[1], list(self.tried))


def bisect_parameter(
    queries_at: Callable[[float], float],
    method: str,
    target: float,
    iterations: int = 10,
    tolerance: float = 0.0,
    bracket: tuple[float, float] | None = None,
) -> CalibrationResult:
    """Bisection on ``queries_at`` (mean queries per episode as a function of the parameter) for ``target``
    (:class:`Bisection` says when it stops)."""
    search = Bisection(method, target, iterations, tolerance, bracket)
    while not search.done:
        parameter = search.next_parameter()
        search.record(parameter, queries_at(parameter))
    return search.result()


CalibrationJob = tuple[str, float, float, DrivingSweepConfig, int, float, tuple[float, float] | None]
"""(method, beta, target queries, simulation, iterations, tolerance, bracket): one condition's calibration."""


def calibrate_conditions(jobs: list[CalibrationJob], compute: Compute | None = None) -> list[CalibrationResult]:
    """Every condition's calibration by simulated participants (the robot's model with the condition's beta; the
    simulation's teacher answers), in job order.

    The conditions' bisections advance in rounds: each round evaluates the next parameter of every unfinished
    condition together, as chunked sweep jobs on ``compute``'s engine (:func:`~analysis.sweeps.driving.
    run_driving_points`), so one condition alone still uses every worker. The results are those of one
    condition after the other, since every evaluation's drives depend only on their own seeds (a test).
    """
    searches = [Bisection(method, target, n, tol, bracket) for method, _, target, _, n, tol, bracket in jobs]
    configs = [dataclasses.replace(simulation, beta=beta) for _, beta, _, simulation, *_ in jobs]
    points: list[dict[float, DrivingPoint]] = [{} for _ in jobs]
    while pending := [index for index, search in enumerate(searches) if not search.done]:
        batch = [(configs[i], searches[i].method, searches[i].next_parameter()) for i in pending]
        evaluated = run_driving_points(batch, compute, desc="calibration")
        for index, point, (_, method, parameter) in zip(pending, evaluated, batch, strict=True):
            points[index][parameter] = point
            searches[index].record(parameter, point.point.mean_queries)
            # each evaluation simulates every participant's block (minutes): say where the search stands
            queries = point.point.mean_queries
            print(f"{method}: tried {parameter:.6g} -> {queries:.2f} queries per drive", file=sys.stderr, flush=True)
    results = []
    for index, search in enumerate(searches):
        result = search.result()
        by_position = queries_by_position(points[index][result.parameter], configs[index].block_size)
        results.append(dataclasses.replace(result, by_position=by_position))
    return results


def calibrate_condition(
    method: str,
    beta: float,
    target: float,
    simulation: DrivingSweepConfig,
    iterations: int = 10,
    tolerance: float = 0.0,
    bracket: tuple[float, float] | None = None,
) -> CalibrationResult:
    """One condition's calibration in this process (:func:`calibrate_conditions`)."""
    job = (method, beta, target, simulation, iterations, tolerance, bracket)
    return calibrate_conditions([job], Compute(workers=1))[0]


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
