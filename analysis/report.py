"""``interject report``: Table I (Markdown, LaTeX, CSV), the tests behind it, plots and an HTML page.

Besides Table I's marks, ``differences.csv``/``.md`` state the proposed method's mean paired difference from
each baseline on every objective measure with a 95% bootstrap interval (:mod:`analysis.differences`).

Pilot participants (pilot links) are left out unless ``include_pilots`` keeps them; either way, where a study
has pilots, the first line of Table I says so (:func:`pilot_notice`).

Everything is a pure function of the study data, written with fixed number formats, so running the report
again on the same database regenerates the same files byte for byte.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.data import StudyData, load_study, pilot_participants
from analysis.differences import PROPOSED_METHOD, differences_markdown, paired_differences
from analysis.metrics import by_position, episode_metrics, participant_metrics, study_episodes
from analysis.table1 import TABLE1_COLUMNS, Table1, build_table1, to_csv, to_latex, to_markdown

METHOD_LABELS = {"evoi": "Ours", "uncertainty": "Uncertainty", "random": "Random"}
METHOD_ORDER = ("evoi", "uncertainty", "random")


@dataclass(frozen=True)
class Report:
    """What the report wrote: the table and the files."""

    table: Table1
    files: list[Path]


def condition_methods(data: StudyData) -> dict[str, str]:
    """Each condition id's querying method."""
    assignments = data["condition_assignments"][["condition_id", "method"]].drop_duplicates()
    return {str(c): str(m) for c, m in zip(assignments["condition_id"], assignments["method"], strict=True)}


def proposed_and_baselines(data: StudyData) -> tuple[str, list[str]] | None:
    """The one condition running the proposed method (EVOI) and the others, in report order; None unless
    exactly one condition runs it."""
    methods = condition_methods(data)
    proposed = [c for c, m in methods.items() if m == PROPOSED_METHOD]
    if len(proposed) != 1:
        return None
    order, _ = condition_labels(data)
    return proposed[0], [c for c in order if c != proposed[0]]


def condition_labels(data: StudyData) -> tuple[list[str], dict[str, str]]:
    """Conditions ordered Ours, Uncertainty, Random (then by id), labelled by method."""
    methods = condition_methods(data)
    rank = {m: k for k, m in enumerate(METHOD_ORDER)}
    order = sorted(methods, key=lambda c: (rank.get(methods[c], len(rank)), c))
    counts = pd.Series([methods[c] for c in order]).value_counts()
    labels = {c: METHOD_LABELS.get(methods[c], methods[c]) if counts[methods[c]] == 1 else c for c in order}
    return order, labels


def _plot_metrics(table: Table1, labels: dict[str, str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [c for c in TABLE1_COLUMNS if c.metric in set(table.summary["metric"])]
    ncols = 5
    nrows = int(np.ceil(len(columns) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.0 * ncols, 2.6 * nrows), dpi=120, squeeze=False)
    for ax, column in zip(axes.flat, columns, strict=False):
        rows = table.summary[table.summary["metric"] == column.metric].set_index("condition").loc[table.conditions]
        colors = ["tab:blue" if best else "tab:gray" for best in rows["best"]]
        ax.bar(range(len(rows)), rows["mean"], yerr=rows["se"], color=colors, capsize=3)
        ax.set_xticks(range(len(rows)), [labels[c] for c in table.conditions], fontsize=8)
        ax.set_title(column.header, fontsize=9)
    for ax in list(axes.flat)[len(columns) :]:
        ax.axis("off")
    fig.suptitle("Mean ± SE per condition (blue: best up to significance)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def _plot_query_times(data: StudyData, labels: dict[str, str], order: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = study_episodes(data)
    decisions = data["decisions"]
    shown = data["queries"][["decision_id"]].merge(decisions, left_on="decision_id", right_on="id")
    shown = shown.merge(episodes[["episode_id", "condition"]], on="episode_id")
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    bins = np.arange(0, max(float(episodes["duration_s"].max()) if len(episodes) else 1.0, 1.0) + 2, 2)
    n_episodes = episodes.groupby("condition").size()
    for condition in order:
        times = shown.loc[shown["condition"] == condition, "t_s"].to_numpy()
        counts, edges = np.histogram(times, bins=bins)
        per_episode = counts / max(int(n_episodes.get(condition, 0)), 1)
        ax.step(edges[:-1], per_episode, where="post", label=labels[condition])
    ax.set_xlabel("simulated time in the episode [s]")
    ax.set_ylabel("questions per episode (2 s bins)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def _plot_response_times(data: StudyData, labels: dict[str, str], order: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = study_episodes(data)
    answered = data["queries"].merge(episodes[["episode_id", "condition"]], on="episode_id")
    answered = answered[answered["response_time_ms"].notna()]
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    values = [answered.loc[answered["condition"] == c, "response_time_ms"].to_numpy() / 1000 for c in order]
    ax.boxplot(values, tick_labels=[labels[c] for c in order], showfliers=True)
    ax.set_ylabel("time to answer [s]")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def position_table(positions: pd.DataFrame, order: list[str], labels: dict[str, str]) -> pd.DataFrame:
    """:func:`analysis.metrics.by_position` wide: a row per (measure, condition), a column per drive position,
    cells "mean ± SE" in Table I's number format."""
    rows = []
    for column in TABLE1_COLUMNS:
        of_metric = positions[positions["metric"] == column.metric]
        for condition in order:
            cells = of_metric[of_metric["condition"] == condition].set_index("position")
            if cells.empty:
                continue
            row = {"measure": column.header, "method": labels[condition]}
            row |= {
                f"drive {position}": f"{cell['mean']:.{column.digits}f} ± {cell['se']:.{column.digits}f}"
                for position, cell in cells.iterrows()
            }
            rows.append(row)
    return pd.DataFrame(rows)


def scenario_counts(drives: pd.DataFrame, order: list[str], labels: dict[str, str]) -> pd.DataFrame:
    """Drives per condition, scenario (seed) and position: how balanced the study's scenario order was."""
    counted = drives.drop_duplicates("episode_id")
    table = pd.crosstab([counted["condition"], counted["seed"]], counted["position"])
    table = table.reindex([c for c in order if c in table.index.get_level_values(0)], level=0)
    table.columns = [f"drive {position}" for position in table.columns]
    table = table.reset_index()
    return table.assign(condition=table["condition"].map(labels)).rename(columns={"condition": "method"})


def _order_note(drives: pd.DataFrame) -> str:
    if (drives["scenario_index"] == drives["position"] - 1).all():
        return (
            "Every block drove its scenarios in the listed order (fixed): drive position and scenario are the "
            "same thing here, so a change over the positions may as well be a difference between scenarios."
        )
    return "The scenario order varied across participants (counts below), so position and scenario are apart."


def _positions_html(drives: pd.DataFrame, positions: pd.DataFrame, order: list[str], labels: dict[str, str]) -> str:
    if drives.empty:
        return "<p>No completed drives.</p>"
    return (
        f"<p>{html.escape(_order_note(drives))}</p>\n"
        f"{position_table(positions, order, labels).to_html(index=False)}\n"
        "<h3>Drives per scenario and position</h3>\n"
        f"{scenario_counts(drives, order, labels).to_html(index=False)}"
    )


def _html(
    data: StudyData,
    table: Table1,
    labels: dict[str, str],
    markdown: str,
    metrics_note: pd.DataFrame,
    positions_html: str,
) -> str:
    summary_rows = table.summary.assign(condition=table.summary["condition"].map(labels))
    tests = table.tests.copy()
    if not tests.empty:
        tests["condition_a"] = tests["condition_a"].map(labels)
        tests["condition_b"] = tests["condition_b"].map(labels)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Interject report: {html.escape(data.slug)}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;color:#111}}
table{{border-collapse:collapse;margin:1rem 0}}td,th{{border:1px solid #bbb;padding:.25rem .5rem;text-align:right}}
th{{background:#eee}}img{{max-width:100%}}code{{background:#f3f3f3}}</style></head><body>
<h1>Study <code>{html.escape(data.slug)}</code></h1>
<p><strong>{html.escape(synthetic_notice(metrics_note))}</strong></p>
<p>Protocol sha256 <code>{html.escape(data.protocol_sha256)}</code>. Mean ± standard error over participants;
bold: best up to significance (paired Wilcoxon signed-rank, Holm-adjusted within each measure, p &lt; 0.05).</p>
<h2>Table I</h2>
<pre>{html.escape(markdown)}</pre>
{summary_rows.to_html(index=False, float_format=lambda v: f"{v:.4f}")}
<h2>Pairwise tests</h2>
{tests.to_html(index=False, float_format=lambda v: f"{v:.4g}") if not tests.empty else "<p>No tests.</p>"}
<h2>Measures by condition</h2><img src="metrics.png" alt="Mean and standard error of every measure per condition">
<h2>Measures by drive position in the block</h2>
<p>Mean ± standard error over participants of each drive's measure, by the drive's position in its block
(<code>by_position.csv</code>).</p>
{positions_html}
<h2>Questions over time within an episode</h2><img src="queries_over_time.png" alt="Questions per episode over time">
<h2>Time to answer</h2><img src="response_times.png" alt="Response times per condition">
</body></html>
"""


def synthetic_notice(metrics: pd.DataFrame) -> str:
    """A line saying how many participants are simulated; empty when none are."""
    people = metrics.drop_duplicates("participant")
    synthetic = int(people["synthetic"].sum())
    if synthetic == 0:
        return ""
    return f"SYNTHETIC DATA: {synthetic} of {len(people)} participants are simulated (interject bots), not people.\n\n"


def pilot_notice(data: StudyData) -> str:
    """A line saying how many pilot participants were left out, or kept; empty when the study has none."""
    kept = len(pilot_participants(data))
    if kept:
        return (
            f"PILOT DATA: {kept} of {len(data['participants'])} participants are pilots (pilot links), kept "
            "by --include-pilots.\n\n"
        )
    if data.pilots_left_out:
        return f"{data.pilots_left_out} pilot participant(s) left out (--include-pilots keeps them).\n\n"
    return ""


def write_report(
    source: str | Path, out: Path, slug: str | None = None, real_only: bool = False, include_pilots: bool = False
) -> Report:
    """Compute everything from ``source`` (database URL or export) and write it under ``out``.

    ``real_only`` leaves simulated participants out; otherwise every file that includes them says so.
    ``include_pilots`` keeps the pilot participants, whom the report otherwise leaves out.
    """
    data = load_study(source, slug, include_pilots=include_pilots)
    order, labels = condition_labels(data)
    metrics = participant_metrics(data)
    drives = episode_metrics(data)
    if real_only:
        metrics = metrics[~metrics["synthetic"]].reset_index(drop=True)
        drives = drives[~drives["synthetic"]].reset_index(drop=True)
    positions = by_position(drives)
    table = build_table1(metrics, order)
    out.mkdir(parents=True, exist_ok=True)
    notice = pilot_notice(data) + synthetic_notice(metrics)
    markdown = notice + to_markdown(table, labels)
    files = {
        "table1.md": markdown,
        "table1.tex": to_latex(table, labels),
        "table1.csv": to_csv(table),
        "tests.csv": table.tests.to_csv(index=False, float_format="%.6g"),
        "metrics.csv": metrics.to_csv(index=False, float_format="%.6f"),
        "by_position.csv": positions.to_csv(index=False, float_format="%.6f"),
    }
    roles = proposed_and_baselines(data)
    if roles is not None:  # the proposed method minus each baseline, with intervals
        differences = paired_differences(metrics, *roles)
        files["differences.csv"] = differences.to_csv(index=False, float_format="%.6g")
        files["differences.md"] = notice + differences_markdown(differences, labels)
    written = []
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    _plot_metrics(table, labels, out / "metrics.png")
    _plot_query_times(data, labels, order, out / "queries_over_time.png")
    _plot_response_times(data, labels, order, out / "response_times.png")
    positions_html = _positions_html(drives, positions, order, labels)
    (out / "report.html").write_text(_html(data, table, labels, markdown, metrics, positions_html))
    written += [out / n for n in ("metrics.png", "queries_over_time.png", "response_times.png", "report.html")]
    return Report(table, written)
