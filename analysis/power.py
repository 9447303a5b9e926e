"""Plan a study before recruiting: the power of its Table I tests, by simulation.

How many participants does a protocol need to show a difference between two of its methods? This answers it
with everything a study already has: the protocol (conditions at their calibrated parameters, seeds,
scenario order, block size), the robot, simulated people (:mod:`analysis.teacher`) and the analysis itself.

1. **A pool of simulated participants** (:func:`simulate_pool`). Participant ``k`` draws a persona and its
   stated preferences as ``interject bots`` does, then drives every condition's block on the protocol's seeds
   in the order the server gives the ``k``-th participant to enter, the belief carried across the block, and
   answers with the configured teacher. Conditions do not interact offline (each block starts from the
   prior), so the order of the conditions does not change a participant's drives. Each (participant,
   condition) gets the study's per-block measures, defined as :mod:`analysis.metrics` defines them over the
   stored 15 Hz frames: questions, repetitive questions and crashes per drive, the return under the stated
   preferences, and speed non-adherence (speed-first participants) or lane adherence (lane-first). The
   Likert items are left out: the bots' ratings are a synthetic model of those very measures, not evidence.
2. **Studies drawn from the pool** (:func:`draw_study`): ``n`` participants, entry slot ``k`` taking a pool
   participant of the scenario-order row the server would give slot ``k`` (row ``k mod R``), drawn with
   replacement (a bootstrap), each draw a separate participant.
3. **The report's analysis** on each drawn study: the tests behind ``interject report``'s Table I
   (:func:`analysis.stats.compare_conditions` per measure, as :func:`analysis.table1.build_table1` calls it):
   paired Wilcoxon signed-rank tests between every pair of conditions, Holm-corrected within each measure,
   only participants with the measure (the stated-priority filter) in both conditions.
4. **Power** (:func:`power_table`): per measure, pair and ``n``, the share of drawn studies with a significant
   difference (Holm p < alpha) in each direction, and the smallest ``n`` reaching 80% in the direction the
   whole pool shows.

Every draw is seeded: the same pool, ``n``, replicates and seed give the same table.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.stats import compare_conditions
from analysis.sweeps.driving import DrivingPoint, DrivingSweepConfig, block_persona, run_driving_points
from analysis.table1 import TABLE1_COLUMNS
from backend.compute import Compute, run_jobs

ALPHA = 0.05
TARGET_POWER = 0.8
POOL_COLUMNS = ("participant", "row", "condition", "metric", "value")
#: the measures a pool holds (Table I's objective columns)
POOL_METRICS = (
    "queries",
    "repetitive",
    "crash_rate",
    "return_stated",
    "speed_non_adherence_percent",
    "lane_adherence",
)


@dataclass(frozen=True)
class PowerCondition:
    """A protocol condition at its parameter (the CLI reads them from the protocol)."""

    id: str
    method: str
    param: float
    beta: float
    seeds: tuple[int, ...]
    index: int


def pool_jobs(
    simulation: DrivingSweepConfig, conditions: Sequence[PowerCondition], pool: int, block: int
) -> list[tuple[DrivingSweepConfig, str, float]]:
    """One sweep point per condition: ``pool`` participants driving its block on its seeds and order."""
    return [
        (
            dataclasses.replace(
                simulation,
                episodes=pool * block,
                block_size=block,
                scenario_seeds=c.seeds,
                condition_index=c.index,
                beta=c.beta,
                tasks="persona",
            ),
            c.method,
            c.param,
        )
        for c in conditions
    ]


def block_measures(config: DrivingSweepConfig, point: DrivingPoint, participant: int) -> list[tuple[str, float]]:
    """The per-block measures of one participant's block of one condition (module docstring, step 1)."""
    block = point.episodes[participant * config.block_size : (participant + 1) * config.block_size]
    persona = block_persona(config, participant)
    measures = [
        ("queries", float(np.mean([d.queries for d in block]))),
        ("repetitive", float(np.mean([d.repetitive for d in block]))),
        ("crash_rate", float(np.mean([d.crashed for d in block]))),
        ("return_stated", float(np.mean([d.score for d in block]))),
    ]
    weights = np.array([d.substeps for d in block], dtype=float)
    if persona.priority == "speed":
        mean_speed = float(np.average([d.mean_speed for d in block], weights=weights))
        preferred = persona.preferred_speed_m_s
        measures.append(("speed_non_adherence_percent", 100.0 * abs(mean_speed - preferred) / preferred))
    else:
        measures.append(("lane_adherence", float(np.average([d.lane_adherence for d in block], weights=weights))))
    return measures


def simulate_pool(
    simulation: DrivingSweepConfig,
    conditions: Sequence[PowerCondition],
    pool: int,
    block: int,
    scenario_rows: int,
    compute: Compute | None = None,
) -> pd.DataFrame:
    """The pool's measures, long form (:data:`POOL_COLUMNS`); ``row`` is each participant's scenario-order row."""
    jobs = pool_jobs(simulation, conditions, pool, block)
    points = run_driving_points(jobs, compute, desc="power: pool drives")
    rows = []
    for condition, (config, _, _), point in zip(conditions, jobs, points, strict=True):
        for k in range(pool):
            rows += [(k, k % scenario_rows, condition.id, m, v) for m, v in block_measures(config, point, k)]
    return pd.DataFrame(rows, columns=list(POOL_COLUMNS))


def pool_key(**settings: object) -> str:
    """A short hash of everything a pool depends on (its cache file's name)."""
    text = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cached_pool(path: Path, simulate) -> pd.DataFrame:
    """The pool at ``path`` if it was simulated before, else ``simulate()`` written there."""
    if path.exists():
        return pd.read_csv(path)
    pool = simulate()
    path.parent.mkdir(parents=True, exist_ok=True)
    pool.to_csv(path.with_suffix(".tmp"), index=False, float_format="%.10g")
    path.with_suffix(".tmp").replace(path)
    return pool


def draw_study(pool: pd.DataFrame, n: int, rng: np.random.Generator) -> pd.DataFrame:
    """``n`` participants drawn with replacement, entry slot ``k`` from the pool's participants of row
    ``k mod R`` (the server's balanced assignment), each draw relabelled as its own participant."""
    members = pool.groupby("row")["participant"].unique()
    rows = sorted(members.index)
    chosen = [rng.choice(members[rows[k % len(rows)]]) for k in range(n)]
    indexed = pool.set_index("participant")
    study = indexed.loc[chosen].reset_index()
    sizes = indexed.groupby(level=0).size().loc[chosen].to_numpy()
    study["participant"] = np.repeat([f"s{slot}" for slot in range(n)], sizes)
    return study


def study_tests(study: pd.DataFrame, conditions: list[str]) -> pd.DataFrame:
    """The report's Table I tests on a study (:func:`analysis.stats.compare_conditions` per measure, as
    :func:`analysis.table1.build_table1` runs them): metric, condition_a, condition_b, n, p_holm, rank_biserial."""
    tests = []
    for column in TABLE1_COLUMNS:
        table = study[(study["metric"] == column.metric) & study["condition"].isin(conditions)]
        if not table.empty:
            tests.append(compare_conditions(table, column.metric))
    frame = pd.concat(tests, ignore_index=True)
    return frame[["metric", "condition_a", "condition_b", "n", "p_holm", "rank_biserial"]]


def _replicates(job: tuple[pd.DataFrame, list[str], int, int, int, float]) -> pd.DataFrame:
    """Significance of every test in ``replicates`` drawn studies of size ``n`` (one worker's share)."""
    pool, conditions, n, replicates, seed, alpha = job
    rng = np.random.default_rng([seed, n])
    results = []
    for r in range(replicates):
        tests = study_tests(draw_study(pool, n, rng), conditions).assign(n_participants=n, replicate=r)
        results.append(tests)
    frame = pd.concat(results, ignore_index=True)
    significant = frame["p_holm"] < alpha
    return frame.assign(
        a_greater=significant & (frame["rank_biserial"] > 0), b_greater=significant & (frame["rank_biserial"] < 0)
    )


def power_table(
    pool: pd.DataFrame,
    conditions: list[str],
    sizes: Sequence[int],
    replicates: int,
    seed: int = 0,
    alpha: float = ALPHA,
    compute: Compute | None = None,
) -> pd.DataFrame:
    """Per measure, pair and study size: the share of ``replicates`` drawn studies significant in each direction.

    Columns: metric, condition_a, condition_b, n, power_a_greater, power_b_greater, power, pool_direction
    (``a>b``, ``b>a`` or ``none``: the sign of the whole pool's rank-biserial), power_pool_direction.
    """
    jobs = [(pool, conditions, int(n), replicates, seed, alpha) for n in sizes]
    parts = run_jobs(_replicates, jobs, compute or Compute(workers=1), desc="power: study sizes")
    draws = pd.concat(parts, ignore_index=True)
    keys = ["metric", "condition_a", "condition_b", "n_participants"]
    table = (
        draws.groupby(keys, sort=False)
        .agg(power_a_greater=("a_greater", "mean"), power_b_greater=("b_greater", "mean"))
        .reset_index()
        .rename(columns={"n_participants": "n"})
    )
    table["power"] = table["power_a_greater"] + table["power_b_greater"]
    whole = study_tests(pool, conditions).set_index(["metric", "condition_a", "condition_b"])["rank_biserial"]
    direction = [
        "a>b" if whole.get(k, 0.0) > 0 else "b>a" if whole.get(k, 0.0) < 0 else "none"
        for k in zip(table["metric"], table["condition_a"], table["condition_b"], strict=True)
    ]
    table["pool_direction"] = direction
    table["power_pool_direction"] = np.select(
        [table["pool_direction"] == "a>b", table["pool_direction"] == "b>a"],
        [table["power_a_greater"], table["power_b_greater"]],
        0.0,
    )
    return table


def recommended_sizes(table: pd.DataFrame, target: float = TARGET_POWER) -> pd.DataFrame:
    """Per measure and pair, the smallest tried n whose power in the pool's direction reaches ``target``
    (NaN where none does)."""
    rows = []
    for (metric, a, b), group in table.groupby(["metric", "condition_a", "condition_b"], sort=False):
        group = group.sort_values("n")
        enough = group[group["power_pool_direction"] >= target]
        direction = group["pool_direction"].iloc[0]
        rows.append((metric, a, b, direction, float(enough["n"].iloc[0]) if len(enough) else np.nan))
    return pd.DataFrame(rows, columns=["metric", "condition_a", "condition_b", "pool_direction", "recommended_n"])


def plot_power(table: pd.DataFrame, out_dir: Path, labels: dict[str, str] | None = None) -> list[Path]:
    """One PNG per measure: power in the pool's direction against n, a line per pair, 80% marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = labels or {}
    names = {c.metric: c.header for c in TABLE1_COLUMNS}
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for metric in table["metric"].unique():
        group = table[table["metric"] == metric]
        figure, ax = plt.subplots(figsize=(5.2, 3.6))
        for a, b in group[["condition_a", "condition_b"]].drop_duplicates().itertuples(index=False, name=None):
            pair = group[(group["condition_a"] == a) & (group["condition_b"] == b)].sort_values("n")
            sign = {"a>b": ">", "b>a": "<"}.get(str(pair["pool_direction"].iloc[0]), "=")
            label = f"{labels.get(str(a), str(a))} {sign} {labels.get(str(b), str(b))}"
            ax.plot(pair["n"], pair["power_pool_direction"], marker="o", label=label)
        ax.axhline(TARGET_POWER, color="grey", linestyle="--", linewidth=0.8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("participants")
        ax.set_ylabel("power (Holm p < 0.05, pool's direction)")
        ax.set_title(names.get(metric, metric))
        ax.legend(fontsize=8)
        figure.tight_layout()
        path = out_dir / f"power_{metric}.png"
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths


def summary_markdown(
    table: pd.DataFrame,
    recommended: pd.DataFrame,
    *,
    protocol: str,
    teacher: str,
    pool: int,
    replicates: int,
    alpha: float = ALPHA,
    labels: dict[str, str] | None = None,
) -> str:
    """A pre-registration paragraph and the recommended sizes as Markdown."""
    labels = labels or {}
    names = {c.metric: c.header for c in TABLE1_COLUMNS}
    sizes = ", ".join(str(int(n)) for n in sorted(table["n"].unique()))
    lines = [
        f"**Planned analysis ({protocol}).** Each participant takes every condition (within-subject). For each "
        "measure (questions, repetitive questions and crashes per drive, return under the stated preferences; "
        "speed non-adherence for participants whose stated priority is speed, lane adherence for those whose "
        "priority is the lane), every pair of conditions is compared by a two-sided paired Wilcoxon "
        f"signed-rank test, Holm-corrected within the measure, at alpha = {alpha:g}. The sample size was "
        f"chosen by simulation (`interject power`): a pool of {pool} simulated participants ({teacher}), "
        f"{replicates} studies drawn per size ({sizes} participants), balanced over scenario orders as the "
        f"server assigns them; a difference counts as detected when Holm p < {alpha:g} in the pool's direction.",
        "",
        "| measure | pair | pool's direction | smallest n with 80% power |",
        "|---|---|---|---|",
    ]
    columns = ["metric", "condition_a", "condition_b", "pool_direction", "recommended_n"]
    for metric, first, second, direction, n in recommended[columns].itertuples(index=False, name=None):
        a, b = labels.get(str(first), str(first)), labels.get(str(second), str(second))
        sign = {"a>b": f"{a} > {b}", "b>a": f"{a} < {b}"}.get(str(direction), "no difference")
        if direction == "none":
            size = "(none to detect)"
        elif np.isfinite(float(n)):
            size = f"{int(n)}"
        else:
            size = f"more than {sizes.split(', ')[-1]}"
        lines.append(f"| {names.get(str(metric), str(metric))} | {a} vs {b} | {sign} | {size} |")
    return "\n".join(lines) + "\n"


def write_power(
    table: pd.DataFrame,
    out: Path,
    *,
    protocol: str,
    teacher: str,
    pool: int,
    replicates: int,
    labels: dict[str, str] | None = None,
) -> str:
    """power.csv, recommended.csv, one power_<measure>.png each and summary.md under ``out``; the summary."""
    out.mkdir(parents=True, exist_ok=True)
    recommended = recommended_sizes(table)
    table.to_csv(out / "power.csv", index=False, float_format="%.4g")
    recommended.to_csv(out / "recommended.csv", index=False)
    plot_power(table, out, labels)
    summary = summary_markdown(
        table, recommended, protocol=protocol, teacher=teacher, pool=pool, replicates=replicates, labels=labels
    )
    (out / "summary.md").write_text(summary)
    return summary
