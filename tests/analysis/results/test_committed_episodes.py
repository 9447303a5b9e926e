"""Every committed sweep's per-episode table is its CSV, drive by drive: the same points (besides the
references), and each point's mean questions and mean score as its CSV row has them."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis.compare import episodes_path, pool_episodes, read_episodes, write_comparison

RESULTS = Path(__file__).resolve().parents[3] / "analysis" / "results"
SWEEPS = sorted(p for p in RESULTS.rglob("*.csv") if episodes_path(p).exists() and not p.stem.endswith("_episodes"))


def test_there_are_committed_sweeps_with_episode_tables():
    assert any(p.parent.name == "driving" and p.name == "sweep.csv" for p in SWEEPS)


@pytest.mark.parametrize("sweep", SWEEPS, ids=[str(p.relative_to(RESULTS)) for p in SWEEPS])
def test_the_episode_table_aggregates_to_the_sweep_csv(sweep: Path) -> None:
    rows = pd.read_csv(sweep)
    episodes = read_episodes(episodes_path(sweep))
    grid = episodes[episodes["method"] != "known"]
    means = grid.groupby(["method", "param"]).agg(queries=("queries", "mean"), score=("score", "mean"))
    for row in rows.itertuples(index=False):
        point = means.loc[(row.method, float(f"{row.param:.6g}"))]
        assert point["queries"] == pytest.approx(row.mean_queries, abs=1e-4), row
        assert point["score"] == pytest.approx(row.mean_score, abs=1e-3), row
    extra = set(means.index) - {(m, float(f"{p:.6g}")) for m, p in zip(rows["method"], rows["param"], strict=True)}
    assert extra <= {("random", 0.0)}  # only the never-asking reference, run whether or not the grid has it


@pytest.mark.parametrize("reruns", ["bot_reruns", "bot_reruns_filtered"])
def test_the_bot_reruns_comparison_is_both_seeds_tables_pooled(reruns: str, tmp_path: Path) -> None:
    """``compare/`` is what ``interject compare`` writes from the two seeds' tables, file for file (without and
    with the safety filter)."""
    folder = RESULTS / "driving" / reruns
    tables = [read_episodes(folder / f"seed{seed}_episodes.csv") for seed in (7, 11)]
    write_comparison(pool_episodes(tables), tmp_path, [2.0, 4.0, 6.5], seed=0)
    for name in ("compare.csv", "crashes.csv", "differences.csv", "summary.md"):
        assert (tmp_path / name).read_text() == (folder / "compare" / name).read_text(), name
