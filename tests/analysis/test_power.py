"""Power by simulation (analysis.power): validated on pools whose truth is known, then end to end on a protocol."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import analysis.power as power
from analysis.power import (
    PowerCondition,
    draw_study,
    power_table,
    recommended_sizes,
    simulate_pool,
    summary_markdown,
)
from analysis.sweeps.driving import DrivingSweepConfig
from analysis.teacher import Teacher
from backend.compute import Compute

CONDITIONS = ["ours", "uncertainty", "random"]


def synthetic_pool(size: int, effect: float, seed: int = 0, rows: int = 2) -> pd.DataFrame:
    """``queries`` per participant and condition: a participant level plus noise; ``ours`` is ``effect`` higher."""
    rng = np.random.default_rng(seed)
    records = []
    for k in range(size):
        level = rng.normal(8.0, 2.0)
        for condition in CONDITIONS:
            value = level + rng.normal(0.0, 1.0) + (effect if condition == "ours" else 0.0)
            records.append((k, k % rows, condition, "queries", value))
    return pd.DataFrame(records, columns=list(power.POOL_COLUMNS))


def test_with_no_difference_the_rate_of_significant_results_stays_near_alpha() -> None:
    """Identical conditions: each pair is significant in at most about 5% of studies (Holm makes it fewer). With
    400 studies a rate of 15% would show as more than 10% with near certainty."""
    table = power_table(synthetic_pool(200, effect=0.0), CONDITIONS, sizes=[20], replicates=400, seed=1)
    assert (table["power"] < 0.10).all(), table


def test_a_broken_bootstrap_fails_the_null_test(monkeypatch: pytest.MonkeyPatch) -> None:
    """A draw that reuses one participant for every slot makes every difference the same: nearly every study is
    'significant', which the null test above would catch."""

    def one_participant(pool: pd.DataFrame, n: int, rng: np.random.Generator) -> pd.DataFrame:
        first = pool[pool["participant"] == pool["participant"].iloc[0]]
        return pd.concat([first.assign(participant=f"s{k}") for k in range(n)], ignore_index=True)

    monkeypatch.setattr(power, "draw_study", one_participant)
    table = power_table(synthetic_pool(200, effect=0.0), CONDITIONS, sizes=[20], replicates=50, seed=1)
    assert (table["power"] > 0.10).any()


def test_a_large_planted_effect_reaches_full_power_in_its_direction() -> None:
    table = power_table(synthetic_pool(100, effect=5.0), CONDITIONS, sizes=[10], replicates=60, seed=2)
    mine = table[(table["condition_a"] == "ours") | (table["condition_b"] == "ours")]
    assert (mine["power_pool_direction"] == 1.0).all()
    assert set(mine["pool_direction"]) <= {"a>b", "b>a"}
    ours_first = mine[mine["condition_a"] == "ours"]
    assert (ours_first["pool_direction"] == "a>b").all()
    recommended = recommended_sizes(table)
    assert (recommended[recommended["condition_a"] == "ours"]["recommended_n"] == 10).all()


def test_power_does_not_fall_when_the_study_grows_a_lot() -> None:
    table = power_table(synthetic_pool(200, effect=0.8), CONDITIONS, sizes=[8, 40], replicates=150, seed=3)
    mine = table[table["condition_a"] == "ours"].pivot_table(index="condition_b", columns="n", values="power")
    assert (mine[40] >= mine[8]).all()
    assert (mine[40] > 0.8).all() and (mine[8] < 0.8).all()


def test_a_drawn_study_is_balanced_over_scenario_rows_and_relabels_every_draw() -> None:
    pool = synthetic_pool(12, effect=0.0, rows=3)
    study = draw_study(pool, 9, np.random.default_rng(0))
    assert study["participant"].nunique() == 9
    rows = study.drop_duplicates("participant").sort_values("participant", key=lambda s: s.str[1:].astype(int))
    assert rows["row"].tolist() == [0, 1, 2] * 3


def test_the_pool_of_a_protocol_holds_the_reports_measures(tmp_path) -> None:
    """A real pool on the demo's scale: 4 participants, two conditions, 2 drives of 3 s each, the shipped network."""
    conditions = [
        PowerCondition("ours", "evoi", 0.0143, 10.0, (1, 2), 0),
        PowerCondition("random", "random", 0.5, 10.0, (1, 2), 1),
    ]
    simulation = DrivingSweepConfig(n_hypotheses=8, duration=3, teacher=Teacher("outcome", beta=5.0, mistake=0.1))
    pool = simulate_pool(simulation, conditions, pool=4, block=2, scenario_rows=2, compute=Compute(workers=1))
    per_participant = pool.groupby(["participant", "condition"])["metric"].apply(set)
    for metrics in per_participant:
        assert {"queries", "repetitive", "crash_rate", "return_stated"} <= metrics
        assert len(metrics & {"speed_non_adherence_percent", "lane_adherence"}) == 1
    assert pool.equals(
        simulate_pool(simulation, conditions, pool=4, block=2, scenario_rows=2, compute=Compute(workers=1))
    )
    table = power_table(pool, ["ours", "random"], sizes=[3], replicates=5, seed=0)
    summary = summary_markdown(
        table, recommended_sizes(table), protocol="demo", teacher="outcome", pool=4, replicates=5
    )
    assert "Wilcoxon" in summary and "| Queries | ours vs random |" in summary


def test_interject_power_runs_end_to_end_on_the_demo_and_reuses_its_pool(tmp_path) -> None:
    import subprocess
    import sys

    command = [sys.executable, "-m", "backend.cli", "power", "--protocol", "study_protocols/demo.yaml"]
    command += ["--n", "3,4", "--replicates", "4", "--pool", "4", "--workers", "1"]
    command += ["--out", str(tmp_path / "out"), "--cache-dir", str(tmp_path / "cache")]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600, check=True)
    assert "Wilcoxon" in first.stdout
    written = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"power.csv", "recommended.csv", "summary.md", "power_queries.png"} <= written
    assert len(list((tmp_path / "cache").iterdir())) == 1
    table = pd.read_csv(tmp_path / "out" / "power.csv")
    assert set(table["n"]) == {3, 4}
    second = subprocess.run(command, capture_output=True, text=True, timeout=600, check=True)
    assert "driving sweep" not in second.stderr  # the cached pool, not a new simulation
    assert pd.read_csv(tmp_path / "out" / "power.csv").equals(table)
