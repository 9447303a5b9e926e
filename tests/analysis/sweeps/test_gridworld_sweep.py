"""The GridWorld sweep: reproducible from its seed, and the committed results keep their claims."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.pareto import dominance_violations, read_points
from analysis.sweeps.gridworld import CSV_COLUMNS, PAPER_GRIDS, GridSweepConfig, log_grid, run_point

RESULTS = Path(__file__).resolve().parents[3] / "analysis" / "results" / "gridworld"
COMMITTED = sorted(RESULTS.glob("**/*.csv"))


def test_log_grid_matches_the_papers_step():
    grid = log_grid(*PAPER_GRIDS["evoi"])
    assert grid[0] == pytest.approx(1e-4) and grid[-1] <= 1e-1
    np.testing.assert_allclose(grid[1:] / grid[:-1], 1.05)
    assert len(grid) == 142 and len(log_grid(*PAPER_GRIDS["uncertainty"])) == 236


def test_a_point_is_reproducible_from_the_seed():
    config = GridSweepConfig("maze", episodes=20, seed=3, expert="boltzmann", beta=50.0)
    assert run_point(config, "evoi", 1e-3) == run_point(config, "evoi", 1e-3)
    other_seed = GridSweepConfig("maze", episodes=20, seed=4, expert="boltzmann", beta=50.0)
    assert run_point(config, "random", 0.3) != run_point(other_seed, "random", 0.3)


def test_methods_that_never_ask_share_their_episodes():
    # Common random numbers: with no queries every method runs the prior-mean policy on the same goals.
    config = GridSweepConfig("empty", episodes=30, expert="argmax", beta=50.0)
    silent = [run_point(config, "evoi", 1.0), run_point(config, "uncertainty", 1e9), run_point(config, "random", 0.0)]
    assert {p.mean_queries for p in silent} == {0.0}
    assert len({p.mean_score for p in silent}) == 1


def test_cli_writes_csv_and_plot(tmp_path):
    out, plot = tmp_path / "empty.csv", tmp_path / "empty.png"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "sweep",
            "gridworld",
            "--map",
            "empty",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--out",
            str(out),
            "--plot",
            str(plot),
        ],
        check=True,
        capture_output=True,
    )
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == sum(len(log_grid(*grid)) for grid in PAPER_GRIDS.values())
    assert plot.stat().st_size > 0


def test_results_are_committed():
    names = {path.relative_to(RESULTS).as_posix() for path in COMMITTED}
    assert {"empty.csv", "maze.csv", "rooms.csv"} <= names


@pytest.mark.parametrize("map_name", ["empty", "maze", "rooms"])
def test_evoi_frontier_dominates_both_baselines(map_name):
    # The main sweeps (argmax expert): at every baseline point's number of queries.
    points = read_points(RESULTS / f"{map_name}.csv")
    ours = [p for p in points if p.method == "evoi"]
    for baseline in ("uncertainty", "random"):
        violations = dominance_violations(ours, [p for p in points if p.method == baseline])
        assert violations == [], f"{baseline} beats EVOI beyond one SE at {violations}"


@pytest.mark.parametrize("path", sorted(RESULTS.glob("boltzmann/*.csv")), ids=lambda p: p.name)
def test_evoi_frontier_dominates_with_a_noisy_expert_within_its_query_range(path):
    # With the Boltzmann expert the paper's lowest c (1e-4) stops EVOI at fewer queries than the baselines
    # reach; within the budgets EVOI's grid covers it dominates (results README).
    points = read_points(path)
    ours = [p for p in points if p.method == "evoi"]
    for baseline in ("uncertainty", "random"):
        violations = dominance_violations(ours, [p for p in points if p.method == baseline], within_our_range=True)
        assert violations == [], f"{baseline} beats EVOI beyond one SE at {violations}"


@pytest.mark.parametrize("map_name", ["empty", "maze", "rooms"])
def test_committed_rows_regenerate_exactly(map_name):
    # The committed main sweep: argmax expert, robot beta 50, 200 episodes, seed 0 (README in results).
    config = GridSweepConfig(map_name, episodes=200, seed=0, expert="argmax", beta=50.0)
    rows = {(p.method, f"{p.param:.6g}"): p for p in read_points(RESULTS / f"{map_name}.csv")}
    for method, index in (("evoi", 80), ("random", 14), ("uncertainty", 60)):
        param = float(log_grid(*PAPER_GRIDS[method])[index])
        expected = rows[(method, f"{param:.6g}")]
        fresh = run_point(config, method, param)
        assert fresh.mean_queries == pytest.approx(expected.mean_queries, abs=5e-5)
        assert fresh.mean_score == pytest.approx(expected.mean_score, abs=5e-5)
