"""A study's claims with their uncertainty: the proposed method minus each baseline, per participant.

Table I marks the best method up to significance (Wilcoxon, Holm) but says neither how large a difference is
nor how sure. For every objective measure this gives the mean paired difference (proposed condition minus a
baseline, over the participants measured in both) with a 95% BCa bootstrap interval over participants
(:func:`analysis.stats.bootstrap_interval`). The study's conditions are calibrated to the same question
budget, so these are differences at matched budgets, up to the budgets' own difference (the ``queries`` row).

With the known-task ceiling of :mod:`analysis.known_task` (each participant's stated task driven by the
network's own greedy policy), :func:`gap_shares` gives each method's distance to the ceiling and the share of
a baseline's gap to it that the proposed method closes: ``(proposed - baseline) / (known - baseline)``, a
ratio of means over the participants who have all three, with its interval from the same bootstrap.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from analysis.stats import bootstrap_interval

#: The objective measures of Table I (the Likert items rate the bots' synthetic model, not the methods).
OBJECTIVE_METRICS = (
    "speed_non_adherence_percent",
    "lane_adherence",
    "queries",
    "repetitive",
    "crash_rate",
    "return_stated",
)
#: The method whose advantage is stated (the paper's EVOI, "Ours").
PROPOSED_METHOD = "evoi"
BOOTSTRAP_RESAMPLES = 9999
DIFFERENCE_COLUMNS = ("metric", "condition", "baseline", "n", "difference", "low", "high")
GAP_COLUMNS = (
    "metric",
    "condition",
    "baseline",
    "n",
    "condition_value",
    "baseline_value",
    "known",
    "share_closed",
    "low",
    "high",
)


def _wide(metrics: pd.DataFrame, metric: str) -> pd.DataFrame:
    table = metrics[metrics["metric"] == metric]
    return table.pivot_table(index="participant", columns="condition", values="value", aggfunc="mean")


def paired_differences(
    metrics: pd.DataFrame,
    proposed: str,
    baselines: Sequence[str],
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> pd.DataFrame:
    """Proposed minus each baseline for every objective measure in ``metrics`` (long form, as
    :func:`analysis.metrics.participant_metrics` gives it), with columns :data:`DIFFERENCE_COLUMNS`."""
    rng = np.random.default_rng(seed)
    rows = []
    for metric in OBJECTIVE_METRICS:
        wide = _wide(metrics, metric)
        for baseline in baselines:
            if proposed not in wide or baseline not in wide:
                continue
            paired = wide[[proposed, baseline]].dropna()
            differences = (paired[proposed] - paired[baseline]).to_numpy(dtype=float)
            if differences.size < 2:
                continue

            def mean(idx: np.ndarray, d: np.ndarray = differences) -> np.ndarray:
                return np.array([d[idx].mean()])

            low, high = bootstrap_interval(mean, differences.size, rng, resamples)
            rows.append((metric, proposed, baseline, differences.size, differences.mean(), low[0], high[0]))
    return pd.DataFrame(rows, columns=list(DIFFERENCE_COLUMNS))


def gap_shares(
    metrics: pd.DataFrame,
    known: pd.DataFrame,
    proposed: str,
    baselines: Sequence[str],
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> pd.DataFrame:
    """For each measure of ``known`` (``participant, metric, value``: the known-task ceiling) and baseline:
    both methods' means and the ceiling's over the participants who have all three, and the share of the
    baseline's gap to the ceiling that the proposed method closes, with its interval (columns
    :data:`GAP_COLUMNS`). A share is undefined (NaN) where the baseline already meets the ceiling."""
    rng = np.random.default_rng(seed)
    rows = []
    for metric, ceiling in known.groupby("metric", sort=True):
        wide = _wide(metrics, str(metric)).join(ceiling.set_index("participant")["value"].rename("__known__"))
        for baseline in baselines:
            if proposed not in wide or baseline not in wide:
                continue
            table = wide[[proposed, baseline, "__known__"]].dropna().to_numpy(dtype=float)
            if len(table) < 2:
                continue

            def share(idx: np.ndarray, table: np.ndarray = table) -> np.ndarray:
                ours, base, ceiling_mean = table[idx].mean(axis=0)
                gap = ceiling_mean - base
                return np.array([(ours - base) / gap if gap != 0 else np.nan])

            estimate = share(np.arange(len(table)))[0]
            low, high = bootstrap_interval(share, len(table), rng, resamples)
            means = table.mean(axis=0)
            rows.append((metric, proposed, baseline, len(table), *means, estimate, low[0], high[0]))
    return pd.DataFrame(rows, columns=list(GAP_COLUMNS))


def differences_markdown(differences: pd.DataFrame, labels: dict[str, str]) -> str:
    """The differences as a markdown table (95% BCa intervals over participants in brackets)."""
    lines = [
        "| Measure | Difference | Participants | Mean difference [95% CI] |",
        "|---|---|---|---|",
    ]
    for row in differences.to_dict("records"):
        condition, baseline = str(row["condition"]), str(row["baseline"])
        name = f"{labels.get(condition, condition)} - {labels.get(baseline, baseline)}"
        interval = f"{row['difference']:+.3g} [{row['low']:+.3g}, {row['high']:+.3g}]"
        lines.append(f"| {row['metric']} | {name} | {row['n']} | {interval} |")
    return "\n".join(lines) + "\n"
