"""Statistics pinned to values computed independently (hand formulas and exhaustive enumeration)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from analysis.stats import best_up_to_significance, compare_conditions, holm, mean_se, paired_wilcoxon, rank_biserial


def exact_signed_rank_p(differences: list[float]) -> float:
    """Two-sided exact p of W = min(R+, R-) by enumerating all 2^n sign assignments (no ties, no zeros)."""
    ranks = list(range(1, len(differences) + 1))
    order = sorted(range(len(differences)), key=lambda i: abs(differences[i]))
    rank_of = {i: ranks[k] for k, i in enumerate(order)}
    r_plus = sum(rank_of[i] for i, d in enumerate(differences) if d > 0)
    total = sum(ranks)
    w = min(r_plus, total - r_plus)
    count = sum(
        1
        for signs in itertools.product((0, 1), repeat=len(ranks))
        if min(s := sum(r for r, sign in zip(ranks, signs, strict=True) if sign), total - s) <= w
    )
    return count / 2 ** len(ranks)


def test_mean_and_standard_error():
    mean, se = mean_se(np.array([1.0, 2.0, 4.0, np.nan]))
    assert mean == pytest.approx(7 / 3)
    assert se == pytest.approx(np.std([1, 2, 4], ddof=1) / math.sqrt(3))
    assert mean_se(np.array([5.0])) == (5.0, 0.0)
    assert all(math.isnan(v) for v in mean_se(np.array([])))


def test_wilcoxon_without_ties_matches_exhaustive_enumeration():
    x = np.array([5.1, 4.0, 6.3, 7.2, 3.3, 5.9, 6.6, 4.4])
    y = np.array([4.0, 4.5, 5.0, 5.1, 3.1, 4.2, 6.0, 5.2])
    d = list(x - y)  # magnitudes all distinct, none zero
    result = paired_wilcoxon(x, y)
    ranks = {i: r for r, i in enumerate(sorted(range(8), key=lambda i: abs(d[i])), start=1)}
    r_plus = sum(ranks[i] for i in range(8) if d[i] > 0)
    r_minus = 36 - r_plus
    assert result.n == 8
    assert result.w == min(r_plus, r_minus)
    assert result.p == pytest.approx(exact_signed_rank_p(d), rel=1e-12)
    assert result.rank_biserial == pytest.approx((r_plus - r_minus) / 36)


def test_wilcoxon_with_ties_and_zeros_matches_the_normal_approximation_by_hand():
    # Differences: two zeros (dropped), ties among magnitudes 1 and 2.
    x = np.array([3, 5, 4, 6, 2, 7, 5, 4, 6, 8], dtype=float)
    y = np.array([3, 4, 5, 4, 2, 5, 4, 3, 4, 5], dtype=float)
    d = x - y  # [0, 1, -1, 2, 0, 2, 1, 1, 2, 3]
    nz = d[d != 0]
    magnitudes = np.abs(nz)
    # Average ranks by hand: |1| x4 -> ranks 1..4 (2.5), |2| x3 -> 5..7 (6), |3| -> 8.
    ranks = np.select([magnitudes == 1, magnitudes == 2, magnitudes == 3], [2.5, 6.0, 8.0])
    r_plus, r_minus = ranks[nz > 0].sum(), ranks[nz < 0].sum()
    n = nz.size
    mean_w = n * (n + 1) / 4
    tie_counts = np.array([4, 3, 1])
    var_w = n * (n + 1) * (2 * n + 1) / 24 - (tie_counts**3 - tie_counts).sum() / 48
    z = (min(r_plus, r_minus) - mean_w) / math.sqrt(var_w)
    p_by_hand = math.erfc(abs(z) / math.sqrt(2))
    result = paired_wilcoxon(x, y)
    assert result.n == 8
    assert result.w == min(r_plus, r_minus) == 2.5
    assert result.p == pytest.approx(p_by_hand, rel=1e-9)
    assert result.rank_biserial == pytest.approx((r_plus - r_minus) / (r_plus + r_minus))
    assert rank_biserial(d) == pytest.approx(31 / 36)


def test_all_zero_differences_are_no_evidence():
    result = paired_wilcoxon(np.ones(5), np.ones(5))
    assert (result.n, result.w, result.p, result.rank_biserial) == (0, 0.0, 1.0, 0.0)


def test_holm_matches_the_step_down_formula_by_hand():
    p = np.array([0.01, 0.04, 0.03, 0.20])
    # Sorted: 0.01*4 = 0.04, 0.03*3 = 0.09, 0.04*2 = 0.08 -> running max 0.09, 0.20*1 -> 0.20.
    np.testing.assert_allclose(holm(p), [0.04, 0.09, 0.09, 0.20])
    np.testing.assert_allclose(holm(np.array([0.5, 0.6])), [1.0, 1.0])


def test_compare_conditions_and_best_marking():
    rng = np.random.default_rng(0)
    participants = range(12)
    rows = []
    for pid in participants:
        base = rng.normal()
        rows += [(pid, "A", base + 2.0), (pid, "B", base + rng.normal(0, 0.1)), (pid, "C", base + 1.95)]
    table = pd.DataFrame(rows, columns=["participant", "condition", "value"])
    comparisons = compare_conditions(table, "drove_well")
    assert list(comparisons.columns) == [
        "metric",
        "condition_a",
        "condition_b",
        "n",
        "W",
        "p",
        "p_holm",
        "rank_biserial",
    ]
    assert len(comparisons) == 3
    ab = comparisons[(comparisons.condition_a == "A") & (comparisons.condition_b == "B")].iloc[0]
    assert ab.p_holm < 0.05 and ab.rank_biserial == 1.0
    means = table.groupby("condition")["value"].mean()
    marked = best_up_to_significance(means, comparisons, higher_is_better=True)
    assert "A" in marked and "B" not in marked
    assert best_up_to_significance(means, comparisons, higher_is_better=False) == {"B"}
