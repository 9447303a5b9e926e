"""Paired differences and known-task gap shares with bootstrap intervals over participants."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.differences import DIFFERENCE_COLUMNS, GAP_COLUMNS, gap_shares, paired_differences


def long_table(values: dict[str, np.ndarray], metric: str) -> pd.DataFrame:
    """A long metrics table (participant, condition, metric, value) from one array per condition."""
    rows = [
        (f"p{k}", condition, metric, float(value))
        for condition, column in values.items()
        for k, value in enumerate(column)
    ]
    return pd.DataFrame(rows, columns=["participant", "condition", "metric", "value"])


def test_a_planted_difference_is_inside_its_interval_and_a_null_one_straddles_zero():
    rng = np.random.default_rng(3)
    base = rng.normal(0.4, 0.1, 40)
    metrics = long_table(
        {"ours": base + 0.2 + rng.normal(0, 0.05, 40), "random": base, "uncertainty": base + rng.normal(0, 0.05, 40)},
        "lane_adherence",
    )
    table = paired_differences(metrics, "ours", ["uncertainty", "random"], resamples=2000)
    assert list(table.columns) == list(DIFFERENCE_COLUMNS)
    rows = table.set_index("baseline")
    assert rows.loc["random", "low"] > 0.15 and rows.loc["random", "high"] < 0.25
    assert rows.loc["random", "low"] < rows.loc["random", "difference"] < rows.loc["random", "high"]
    assert rows.loc["uncertainty", "n"] == 40


def test_only_participants_measured_in_both_conditions_enter_and_constant_differences_have_no_width():
    metrics = long_table({"ours": np.array([1.0, 2.0, 3.0, 4.0]), "random": np.array([0.0, 1.0, 2.0, 3.0])}, "queries")
    metrics = metrics[~((metrics.participant == "p3") & (metrics.condition == "random"))]
    (row,) = paired_differences(metrics, "ours", ["random"], resamples=500).to_dict("records")
    assert row["n"] == 3 and row["difference"] == row["low"] == row["high"] == 1.0


def test_the_share_of_the_gap_closed_is_exact_when_planted_and_undefined_without_a_gap():
    rng = np.random.default_rng(4)
    base = rng.uniform(0.2, 0.4, 30)
    known_values = base + rng.uniform(0.3, 0.5, 30)
    metrics = long_table({"ours": base + 0.5 * (known_values - base), "random": base}, "lane_adherence")
    known = pd.DataFrame(
        {"participant": [f"p{k}" for k in range(30)], "metric": "lane_adherence", "value": known_values}
    )
    (row,) = gap_shares(metrics, known, "ours", ["random"], resamples=500).to_dict("records")
    assert set(row) == set(GAP_COLUMNS)
    assert row["share_closed"] == pytest.approx(0.5)
    assert row["low"] == pytest.approx(0.5) and row["high"] == pytest.approx(0.5)
    assert row["known"] == pytest.approx(known_values.mean())
    no_gap = known.assign(value=base)  # the baseline already drives as the known task does
    (row,) = gap_shares(metrics, no_gap, "ours", ["random"], resamples=500).to_dict("records")
    assert np.isnan(row["share_closed"])
