"""Claims with uncertainty: methods compared at matched numbers of questions, and their share of the known-task gap.

A sweep's frontier says which method scores more for its questions, but not by how much, nor with what
certainty. Every sweep runs all its (method, parameter) points on the same episodes (common random numbers)
and writes them one by one (``*_episodes.csv``, :func:`write_episodes`), with two references on the same
episodes: never asking (Random at p = 0) and the robot that knows the task (``known``: the true task's greedy
policy, the ceiling no querying can pass but by chance).

At a budget of ``b`` questions per episode a method's score is read off its curve: its points sorted by mean
questions, joined by straight segments, starting from never asking at 0 questions. Each segment is achievable
(running one setting in a fraction of the episodes and the other in the rest gives every point between them),
and the curve takes every point as it is instead of picking the best ones, which would favour the noisiest
method. Past a method's largest mean it stays at that point's score.

From the curves, at each budget:

- ``score``: each method's score; ``gap_share``: (score - never) / (known - never), the share of what knowing
  the task is worth that the method's questions capture;
- ``difference``: EVOI's score minus each baseline's, at the same budget.

Confidence intervals are 95% BCa bootstrap intervals over episodes (:func:`scipy.stats.bootstrap`): a resample
draws episodes with replacement and recomputes every point's mean questions and score on them, so the
uncertainty of where each curve sits in questions is included, not only its height. Where BCa is undefined
(nearly every resample the same, a share pinned at 100%) the percentile interval stands in.

Run: ``interject compare --episodes analysis/results/driving/sweep_episodes.csv --out DIR``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from analysis.pareto import SweepPoint
from analysis.stats import CONFIDENCE, bootstrap_interval

#: The robot that knows the true task (a pseudo-method of the episode tables).
KNOWN_TASK = ("known", 0.0)
#: Never asking: Random at p = 0 (the same actions as any method that asks nothing).
NEVER_ASK = ("random", 0.0)
#: The method whose advantage is measured.
PROPOSED = "evoi"
EPISODE_COLUMNS = ("method", "param", "episode", "queries", "score", "crashed", "belief_max", "overrides")
BOOTSTRAP_RESAMPLES = 4000


def write_episodes(points: Iterable[SweepPoint], out: Path) -> Path:
    """The per-episode table of a sweep's points (their ``rows``), columns :data:`EPISODE_COLUMNS`."""
    frame = pd.DataFrame(
        [
            (p.method, p.param, r.episode, r.queries, r.score, r.crashed, r.belief_max, r.overrides)
            for p in points
            for r in p.rows
        ],
        columns=list(EPISODE_COLUMNS),
    )
    frame = frame.drop(columns=[c for c in ("crashed", "belief_max", "overrides") if frame[c].isna().all()])
    out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out, index=False, float_format="%.6g")
    return out


def reference_jobs(config, grid: Iterable[tuple[str, float]]) -> list:
    """The (config, method, parameter) jobs of the references a sweep's grid lacks: never asking, knowing the task."""
    present = set(grid)
    return [(config, method, param) for method, param in (NEVER_ASK, KNOWN_TASK) if (method, param) not in present]


def episodes_path(sweep_csv: Path) -> Path:
    """Where a sweep CSV's per-episode table goes: ``sweep.csv`` -> ``sweep_episodes.csv``."""
    return sweep_csv.with_name(f"{sweep_csv.stem}_episodes.csv")


def read_episodes(path: Path) -> pd.DataFrame:
    """A per-episode table, checked: every point covers the same episodes."""
    frame = pd.read_csv(path)
    missing = {"method", "param", "episode", "queries", "score"} - set(frame.columns)
    if missing:
        raise ValueError(f"{path}: missing columns {sorted(missing)}")
    return frame


def pool_episodes(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """Per-episode tables of independent runs of the same points (other seeds) as one table: each table's
    episodes are numbered after the previous tables', in the order given."""
    pooled, offset = [], 0
    for table in tables:
        pooled.append(table.assign(episode=table["episode"] + offset))
        offset += int(table["episode"].max()) + 1
    return pd.concat(pooled, ignore_index=True)


@dataclass(frozen=True)
class Curves:
    """Per-episode questions and scores of every point, as arrays over a common episode axis."""

    episodes: np.ndarray
    methods: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    """method -> (parameters, questions [points x episodes], scores [points x episodes])"""
    never: np.ndarray
    known: np.ndarray

    @classmethod
    def from_table(cls, table: pd.DataFrame) -> Curves:
        episodes = np.sort(table["episode"].unique())
        by_point: dict[tuple[str, float], pd.DataFrame] = {}
        for method, param in table[["method", "param"]].drop_duplicates().itertuples(index=False, name=None):
            rows = table[(table["method"] == method) & (table["param"] == param)].set_index("episode").sort_index()
            if not np.array_equal(rows.index.to_numpy(), episodes):
                raise ValueError(f"point {method}={param:g} does not cover the table's {len(episodes)} episodes")
            by_point[(str(method), float(param))] = rows
        for reference in (NEVER_ASK, KNOWN_TASK):
            if reference not in by_point:
                raise ValueError(f"the table has no {reference[0]}={reference[1]:g} point (a reference)")
        never = by_point.pop(NEVER_ASK)["score"].to_numpy(float)
        known = by_point.pop(KNOWN_TASK)["score"].to_numpy(float)
        methods = {}
        for method in sorted({m for m, _ in by_point}):
            params = sorted(p for m, p in by_point if m == method)
            queries = np.stack([by_point[(method, p)]["queries"].to_numpy(float) for p in params])
            scores = np.stack([by_point[(method, p)]["score"].to_numpy(float) for p in params])
            methods[method] = (np.array(params), queries, scores)
        return cls(episodes, methods, never, known)

    def largest_common_budget(self) -> float:
        """The largest budget every method's curve reaches on the full data."""
        return float(min(queries.mean(axis=1).max() for _, queries, _ in self.methods.values()))


def score_at(queries: np.ndarray, scores: np.ndarray, never_score: float, budget: float) -> float:
    """A method's curve at ``budget``: points (mean questions, mean score) sorted by questions, from never asking."""
    order = np.argsort(queries, kind="stable")
    return float(
        np.interp(budget, np.concatenate([[0.0], queries[order]]), np.concatenate([[never_score], scores[order]]))
    )


def _estimates(curves: Curves, budgets: Sequence[float], baselines: Sequence[str], episodes: np.ndarray) -> np.ndarray:
    """Every estimate on the episodes ``episodes`` (indices): per budget, each method's score and gap share,
    then EVOI minus each baseline."""
    never, known = curves.never[episodes].mean(), curves.known[episodes].mean()
    gap = known - never
    values = []
    for budget in budgets:
        at = {
            method: score_at(queries[:, episodes].mean(axis=1), scores[:, episodes].mean(axis=1), never, budget)
            for method, (_, queries, scores) in curves.methods.items()
        }
        for method in curves.methods:
            values += [at[method], (at[method] - never) / gap if gap != 0 else np.nan]
        values += [at[PROPOSED] - at[baseline] for baseline in baselines]
    return np.array([*values, never, known])


def default_budgets(curves: Curves, count: int = 4) -> list[float]:
    """``count`` budgets evenly spread up to the largest that every method reaches, to one decimal."""
    top = curves.largest_common_budget()
    if top <= 0:
        raise ValueError("some method never asks at any of its points: there is no budget to compare at")
    return sorted({round(top * (k + 1) / count, 1) for k in range(count)} - {0.0})


def compare(
    table: pd.DataFrame,
    budgets: Sequence[float] | None = None,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(scores, differences) at each budget with 95% BCa intervals (module docstring).

    ``scores``: budget, method, score, score_low, score_high, gap_share, gap_low, gap_high (plus rows for the
    ``never`` and ``known`` references). ``differences``: budget, baseline, difference, low, high (EVOI minus
    the baseline at the budget).
    """
    curves = Curves.from_table(table)
    if PROPOSED not in curves.methods:
        raise ValueError(f"the table has no {PROPOSED} points")
    budgets = list(budgets) if budgets is not None else default_budgets(curves)
    baselines = [m for m in curves.methods if m != PROPOSED]
    n = len(curves.episodes)
    estimate = _estimates(curves, budgets, baselines, np.arange(n))
    low, high = bootstrap_interval(
        lambda idx: _estimates(curves, budgets, baselines, idx), n, np.random.default_rng(seed), resamples
    )
    values = iter(zip(estimate, low, high, strict=True))
    score_rows, difference_rows = [], []
    for budget in budgets:
        for method in curves.methods:
            score, share = next(values), next(values)
            score_rows.append((budget, method, *score, *share))
        for baseline in baselines:
            difference_rows.append((budget, baseline, *next(values)))
    for name in ("never", "known"):
        value = next(values)
        score_rows.append(
            (np.nan, name, *value, float(name == "known"), float(name == "known"), float(name == "known"))
        )
    scores = pd.DataFrame(
        score_rows, columns=["budget", "method", "score", "score_low", "score_high", "gap_share", "gap_low", "gap_high"]
    )
    differences = pd.DataFrame(difference_rows, columns=["budget", "baseline", "difference", "low", "high"])
    return scores, differences


def crash_interval(crashes: int, drives: int) -> tuple[float, float]:
    """95% Wilson interval of a crash rate (well behaved at 0 of n)."""
    interval = stats.binomtest(crashes, drives).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(interval.low), float(interval.high)


def crash_rates(table: pd.DataFrame) -> pd.DataFrame:
    """Each point's crash rate with its 95% Wilson interval (tables with a ``crashed`` column), and where the
    table records it, the mean largest posterior probability at the end of crashed and of safe drives."""
    rows = []
    for (method, param), group in table.groupby(["method", "param"], sort=True):
        crashed = group["crashed"].astype(bool)
        crashes, drives = int(crashed.sum()), len(group)
        row = {"method": method, "param": param, "drives": drives, "crashes": crashes, "crash_rate": crashes / drives}
        row["crash_low"], row["crash_high"] = crash_interval(crashes, drives)
        if "belief_max" in group.columns:
            row["belief_max_crashed"] = float(group.loc[crashed, "belief_max"].mean()) if crashes else np.nan
            row["belief_max_safe"] = float(group.loc[~crashed, "belief_max"].mean()) if crashes < drives else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def summary_markdown(scores: pd.DataFrame, differences: pd.DataFrame) -> str:
    """The claims as Markdown: a table per budget of scores and gap shares, and EVOI's differences."""

    def interval(value: float, low: float, high: float, percent: bool = False) -> str:
        if percent:
            return f"{100 * value:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"
        return f"{value:+.3g} [{low:+.3g}, {high:+.3g}]"

    reference = {
        str(method): float(score)
        for method, score in zip(scores["method"], scores["score"], strict=True)
        if method in ("never", "known")
    }
    lines = [
        f"never asking scores {reference['never']:.4g}, knowing the task {reference['known']:.4g}; "
        "95% BCa intervals over episodes in brackets.",
        "",
        "| questions per episode | method | share of the known-task gap | EVOI minus this method |",
        "|---|---|---|---|",
    ]
    difference = {
        (float(budget), str(baseline)): (float(value), float(low), float(high))
        for budget, baseline, value, low, high in differences.itertuples(index=False, name=None)
    }
    measured = scores.dropna(subset=["budget"]).sort_values("budget", kind="stable")
    columns = ["budget", "method", "gap_share", "gap_low", "gap_high"]
    for budget, method, share, low, high in measured[columns].itertuples(index=False, name=None):
        diff = difference.get((float(budget), str(method)))
        shown = interval(*diff) if diff is not None else ""
        lines.append(f"| {float(budget):g} | {method} | {interval(share, low, high, percent=True)} | {shown} |")
    return "\n".join(lines) + "\n"


def write_comparison(table: pd.DataFrame, out: Path, budgets: Sequence[float] | None = None, seed: int = 0) -> str:
    """compare.csv, differences.csv, crashes.csv (where drives can crash) and summary.md under ``out``."""
    scores, differences = compare(table, budgets, seed)
    out.mkdir(parents=True, exist_ok=True)
    scores.to_csv(out / "compare.csv", index=False, float_format="%.6g")
    differences.to_csv(out / "differences.csv", index=False, float_format="%.6g")
    if "crashed" in table.columns:
        crash_rates(table).to_csv(out / "crashes.csv", index=False, float_format="%.6g")
    summary = summary_markdown(scores, differences)
    (out / "summary.md").write_text(summary)
    return summary
