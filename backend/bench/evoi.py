"""EVOI decision latency over all pairs (A = 5) against a per-pair loop (``evoi_reference``)."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from backend.bench.report import BenchCase, BenchResult
from backend.compute import use_one_thread
from backend.querying import EVOIStrategy, evoi_reference

N_ACTIONS = 5
SIZES = (100, 313, 1000, 10000)
BETA = 10.0


def median_seconds(function, repeats: int) -> float:
    """Median wall time of ``function()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def reference_decision(q: np.ndarray, weights: np.ndarray) -> tuple[int, int]:
    """The straightforward decision: explicit posteriors, pair by pair."""
    best, best_pair = -np.inf, (0, 1)
    for i in range(q.shape[1]):
        for j in range(i + 1, q.shape[1]):
            value = evoi_reference(q, weights, BETA, i, j)
            if value > best:
                best, best_pair = value, (i, j)
    return best_pair


def run(sizes: Sequence[int] = SIZES) -> BenchResult:
    """Median latency of one EVOI decision for each library size N (``sizes``: smaller ones for a smoke test)."""
    use_one_thread()
    rng = np.random.default_rng(0)
    strategy = EVOIStrategy(c=0.0)
    cases = []
    for n in sizes:
        q = rng.normal(size=(n, N_ACTIONS))
        weights = rng.dirichlet(np.ones(n))
        ours = median_seconds(
            lambda q=q, w=weights: strategy.decide(q, w, BETA, rng), repeats=2000 if n < 10000 else 300
        )
        baseline = median_seconds(lambda q=q, w=weights: reference_decision(q, w), repeats=max(3, 3000 // n))
        cases.append(BenchCase(f"N={n}, A={N_ACTIONS}", ours * 1e3, baseline * 1e3, "ms per decision"))
    return BenchResult("evoi", "per-pair loop with explicit posteriors (backend.querying.evoi_reference)", cases)
