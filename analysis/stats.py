"""Statistics for within-subject comparisons of conditions (paper Table I).

- :func:`mean_se`: mean and standard error of the mean (sample standard deviation, ddof = 1).
- :func:`paired_wilcoxon`: the Wilcoxon signed-rank test on paired differences (scipy.stats.wilcoxon, zero
  differences dropped as in Wilcoxon's original procedure, tied magnitudes given average ranks), with the
  matched-pairs rank-biserial correlation ``r = (R+ - R-) / (R+ + R-)`` as effect size.
- :func:`holm`: Holm's step-down adjustment of a family of p-values.
- :func:`compare_conditions`: every pair of conditions for one metric, Holm-adjusted within the metric.
- :func:`bootstrap_interval`: 95% BCa bootstrap intervals of a statistic of resampled units (episodes,
  participants), the one interval every claim of the analysis states.

All functions return plain numbers or pandas DataFrames with documented columns.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

#: confidence level of every interval the analysis states
CONFIDENCE = 0.95


def bootstrap_interval(
    statistic: Callable[[np.ndarray], np.ndarray],
    n: int,
    rng: np.random.Generator,
    resamples: int,
) -> tuple[np.ndarray, np.ndarray]:
    """BCa interval of every output of ``statistic(indices)``, resampling ``n`` units with replacement.

    ``statistic`` maps an index array into the units to an array of estimates. A constant output gets a
    zero-width interval; where BCa is undefined (nearly every resample the same, a share pinned at 100%) the
    percentile interval stands in.
    """
    with warnings.catch_warnings():
        # a constant output (a score of 1 in every episode) has no BCa interval; it is handled below
        warnings.simplefilter("ignore", category=stats.DegenerateDataWarning)
        warnings.simplefilter("ignore", category=RuntimeWarning)
        result = stats.bootstrap(
            (np.arange(n),),
            statistic,
            vectorized=False,
            n_resamples=resamples,
            confidence_level=CONFIDENCE,
            method="BCa",
            rng=rng,
        )
    low = np.asarray(result.confidence_interval.low, dtype=float)
    high = np.asarray(result.confidence_interval.high, dtype=float)
    distribution = np.asarray(result.bootstrap_distribution, dtype=float)
    constant = np.ptp(distribution, axis=-1) == 0
    estimate = np.asarray(statistic(np.arange(n)), dtype=float)
    tail = (1 - CONFIDENCE) / 2
    undefined = ~constant & ~(np.isfinite(low) & np.isfinite(high))
    low = np.where(undefined, np.quantile(distribution, tail, axis=-1), low)
    high = np.where(undefined, np.quantile(distribution, 1 - tail, axis=-1), high)
    return np.where(constant, estimate, low), np.where(constant, estimate, high)


def mean_se(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error (ddof = 1) of the finite values; SE is 0 for a single value, NaN for none."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    if values.size == 1:
        return float(values[0]), 0.0
    return float(values.mean()), float(values.std(ddof=1) / np.sqrt(values.size))


@dataclass(frozen=True)
class WilcoxonResult:
    """A paired signed-rank test: ``n`` non-zero differences, W = min(R+, R-), two-sided p."""

    n: int
    w: float
    p: float
    rank_biserial: float


def rank_biserial(differences: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation of paired differences (zeros dropped, average ranks for ties)."""
    d = np.asarray(differences, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    ranks = stats.rankdata(np.abs(d))
    positive, negative = ranks[d > 0].sum(), ranks[d < 0].sum()
    return float((positive - negative) / (positive + negative))


def paired_wilcoxon(x: np.ndarray, y: np.ndarray) -> WilcoxonResult:
    """Two-sided Wilcoxon signed-rank test of x against y, paired by position.

    Differences of zero are dropped (``zero_method="wilcox"``); with no non-zero difference the test is
    undefined and reported with W = 0 and p = 1. The p-value is exact when the non-zero differences have
    distinct magnitudes and number at most 50; otherwise (tied magnitudes or zeros, where the integer-rank
    null distribution no longer applies) it is the normal approximation with the tie-corrected variance and
    no continuity correction.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"paired samples need equal lengths, got {x.shape} and {y.shape}")
    differences = x - y
    nonzero = differences[differences != 0]
    if nonzero.size == 0:
        return WilcoxonResult(0, 0.0, 1.0, 0.0)
    has_ties = np.unique(np.abs(nonzero)).size < nonzero.size
    exact = nonzero.size <= 50 and not has_ties and nonzero.size == differences.size
    result = stats.wilcoxon(
        differences, zero_method="wilcox", alternative="two-sided", method="exact" if exact else "approx"
    )
    return WilcoxonResult(int(nonzero.size), float(result.statistic), float(result.pvalue), rank_biserial(differences))


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm step-down adjusted p-values, in the order given: ``max_{j <= i} min(1, (m - j + 1) p_(j))``."""
    p = np.asarray(p_values, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted_sorted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    adjusted = np.empty(m)
    adjusted[order] = adjusted_sorted
    return adjusted


COMPARISON_COLUMNS = ("metric", "condition_a", "condition_b", "n", "W", "p", "p_holm", "rank_biserial")


def compare_conditions(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Pairwise paired Wilcoxon tests between conditions for one metric, Holm-adjusted within the metric.

    :param table: long table with columns ``participant, condition, value`` for this metric; only
        participants with a value in both conditions of a pair enter that pair's test.
    :returns: one row per pair of conditions with columns :data:`COMPARISON_COLUMNS`; ``rank_biserial`` is
        positive when ``condition_a`` has the larger values.
    """
    wide = table.pivot_table(index="participant", columns="condition", values="value", aggfunc="mean")
    rows = []
    for a, b in itertools.combinations(list(wide.columns), 2):
        paired = wide[[a, b]].dropna()
        result = paired_wilcoxon(paired[a].to_numpy(), paired[b].to_numpy())
        rows.append((metric, a, b, result.n, result.w, result.p, np.nan, result.rank_biserial))
    frame = pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))
    if not frame.empty:
        frame["p_holm"] = holm(frame["p"].to_numpy())
    return frame


def best_up_to_significance(
    means: pd.Series, comparisons: pd.DataFrame, higher_is_better: bool, alpha: float = 0.05
) -> set[Hashable]:
    """Conditions (labels of ``means``' index) to mark best: the best mean, and every condition not
    significantly different from it.

    Significance uses the Holm-adjusted p of the pair (``p_holm < alpha``), as Table I marks the best method
    per column "up to significance".
    """
    finite = means.dropna()
    if finite.empty:
        return set()
    best = finite.idxmax() if higher_is_better else finite.idxmin()
    marked = {best}
    for condition in finite.index:
        if condition == best:
            continue
        pair = comparisons[
            ((comparisons.condition_a == best) & (comparisons.condition_b == condition))
            | ((comparisons.condition_a == condition) & (comparisons.condition_b == best))
        ]
        if pair.empty or not (pair["p_holm"].iloc[0] < alpha):
            marked.add(condition)
    return marked
