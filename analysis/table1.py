"""Table I of the paper from the tidy measures: mean ± SE per condition, best up to significance in bold.

For every measure, conditions are compared pairwise with the paired Wilcoxon signed-rank test over the
participants who have the measure in both conditions, Holm-adjusted within the measure
(:func:`analysis.stats.compare_conditions`). The best mean is marked, together with every condition not
significantly different from it (adjusted p >= 0.05), as the paper marks "best up to significance".
A column whose measure the data lacks is left out; the last one (``return_stated``) is not the paper's and
follows its columns.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass

import pandas as pd

from analysis.stats import best_up_to_significance, compare_conditions, mean_se


@dataclass(frozen=True)
class Column:
    """A column of Table I: the measure, its header, which direction is better and its number format."""

    metric: str
    header: str
    higher_is_better: bool
    digits: int


TABLE1_COLUMNS = (
    Column("important_points", "Important points", True, 2),
    Column("reasonable_options", "Reasonable options", True, 2),
    Column("intelligent_questions", "Intelligent questions", True, 2),
    Column("adapted_well", "Adapted well", True, 2),
    Column("drove_well", "Drove well", True, 2),
    Column("speed_non_adherence_percent", "Speed non-adherence (%)", False, 1),
    Column("lane_adherence", "Lane adherence", True, 2),
    Column("queries", "Queries", False, 2),
    Column("repetitive", "Repetitive", False, 2),
    Column("crash_rate", "Crash rate", False, 2),
    Column("return_stated", "Return (stated)", True, 2),
)


@dataclass(frozen=True)
class Table1:
    """The cells of Table I and the tests behind the bold marks."""

    summary: pd.DataFrame
    """One row per (condition, metric): mean, se, n, best."""
    tests: pd.DataFrame
    """One row per (metric, pair of conditions): W, p, Holm-adjusted p, rank-biserial."""
    conditions: list[str]


def build_table1(metrics: pd.DataFrame, conditions: list[str] | None = None) -> Table1:
    """Summaries and tests of every Table I column present in ``metrics`` (long form)."""
    order = conditions or sorted(metrics["condition"].unique())
    rows, tests = [], []
    for column in TABLE1_COLUMNS:
        table = metrics[metrics["metric"] == column.metric]
        if table.empty:
            continue
        comparisons = compare_conditions(table, column.metric)
        tests.append(comparisons)
        means = {}
        for condition in order:
            values = table.loc[table["condition"] == condition, "value"].to_numpy()
            mean, se = mean_se(values)
            means[condition] = mean
            rows.append({"condition": condition, "metric": column.metric, "mean": mean, "se": se, "n": len(values)})
        marked = best_up_to_significance(pd.Series(means), comparisons, column.higher_is_better)
        for row in rows[-len(order) :]:
            row["best"] = row["condition"] in marked
    summary = pd.DataFrame(rows, columns=["condition", "metric", "mean", "se", "n", "best"])
    test_table = pd.concat(tests, ignore_index=True) if tests else pd.DataFrame()
    return Table1(summary, test_table, order)


def _cell(row: pd.Series, digits: int) -> str:
    if pd.isna(row["mean"]):
        return "–"
    return f"{row['mean']:.{digits}f} ± {row['se']:.{digits}f}"


def _present_columns(table: Table1) -> list[Column]:
    present = set(table.summary["metric"])
    return [c for c in TABLE1_COLUMNS if c.metric in present]


def _entries(table: Table1) -> dict[tuple[Hashable, Hashable], pd.Series]:
    """The summary's row of every (condition, metric)."""
    return {(row["condition"], row["metric"]): row for _, row in table.summary.iterrows()}


def to_markdown(table: Table1, labels: dict[str, str] | None = None) -> str:
    """Markdown, bold for the best up to significance."""
    labels = labels or {}
    columns = _present_columns(table)
    lines = ["| Method | " + " | ".join(c.header for c in columns) + " |", "|---" * (len(columns) + 1) + "|"]
    cells = _entries(table)
    for condition in table.conditions:
        row = [labels.get(condition, condition)]
        for column in columns:
            entry = cells[(condition, column.metric)]
            text = _cell(entry, column.digits)
            row.append(f"**{text}**" if entry["best"] and text != "–" else text)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def to_latex(table: Table1, labels: dict[str, str] | None = None) -> str:
    """A booktabs tabular, ``\\textbf`` for the best up to significance."""
    labels = labels or {}
    columns = _present_columns(table)
    cells = _entries(table)
    out = [
        "\\begin{tabular}{l" + "c" * len(columns) + "}",
        "\\toprule",
        "Method & " + " & ".join(c.header.replace("%", "\\%") for c in columns) + " \\\\",
        "\\midrule",
    ]
    for condition in table.conditions:
        row = [labels.get(condition, condition)]
        for column in columns:
            entry = cells[(condition, column.metric)]
            text = _cell(entry, column.digits).replace("±", "$\\pm$").replace("–", "--")
            row.append(f"\\textbf{{{text}}}" if entry["best"] and not pd.isna(entry["mean"]) else text)
        out.append(" & ".join(row) + " \\\\")
    out += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(out) + "\n"


def to_csv(table: Table1) -> str:
    """The summary as CSV (condition, metric, mean, se, n, best), fixed precision for byte-stable output."""
    return table.summary.to_csv(index=False, float_format="%.6f")
