"""The pushing sweep on a random-weight actor-critic (labelled as such in its manifest): it runs end to end, is
reproducible from its seeds and shares its episodes across methods; and the committed results keep their claims."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.pareto import dominance_violations, frontier_score_at, read_points
from analysis.sweeps.pushing import (
    PAPER_PUSHING_GRIDS,
    PUSHING_CSV_COLUMNS,
    PushingSweepConfig,
    episode_streams,
    make_continuous_strategy,
    run_pushing_point,
)
from backend.envs.pushing import PushingConfig
from models.pushing.artifact import PRETRAINED_DIR, read_manifest
from tests.models.pushing.factories import shipped_random_actor_critic


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return shipped_random_actor_critic(np.random.default_rng(3), tmp_path_factory.mktemp("random_actor_critic"))


def config(model_dir, **overrides) -> PushingSweepConfig:
    base = {"episodes": 2, "n_hypotheses": 6, "n_pairs": 4, "max_queries_per_step": 1, "model_dir": model_dir}
    return PushingSweepConfig(**{**base, **overrides})


def test_point_is_reproducible_and_counts_queries(model_dir):
    first = run_pushing_point(config(model_dir), "random", 1.0)
    assert first == run_pushing_point(config(model_dir), "random", 1.0)
    assert first.point.mean_queries == PushingConfig().horizon  # p = 1 asks once per step (the cap is 1 per state)
    assert run_pushing_point(config(model_dir), "random", 0.0).point.mean_queries == 0.0


def test_methods_that_never_ask_push_the_same_episodes(model_dir):
    silent = [run_pushing_point(config(model_dir), m, p) for m, p in (("evoi", 1e9), ("uncertainty", 1e9))]
    silent.append(run_pushing_point(config(model_dir), "random", 0.0))
    assert len({(s.point.mean_score, s.success_rate) for s in silent}) == 1
    assert all(s.point.mean_queries == 0.0 for s in silent)


def test_evoi_with_a_zero_threshold_asks(model_dir):
    point = run_pushing_point(config(model_dir), "evoi", 0.0).point
    assert point.mean_queries > 0


def test_episode_streams_are_independent_and_fixed_by_seed_and_episode():
    draws = [g.integers(2**31) for g in episode_streams(0, 4)]
    assert draws == [g.integers(2**31) for g in episode_streams(0, 4)]
    assert len(set(draws)) == 3
    assert draws != [g.integers(2**31) for g in episode_streams(0, 5)]


def test_strategy_factory_knows_the_three_methods():
    assert make_continuous_strategy("evoi", 0.03, 200).n_pairs == 200
    assert make_continuous_strategy("uncertainty", 0.01, 7).n_pairs == 7
    assert make_continuous_strategy("random", 0.25, 200).n_pairs == 1
    with pytest.raises(ValueError, match="method"):
        make_continuous_strategy("oracle", 1.0, 1)


def test_cli_writes_csv_and_plot(model_dir, tmp_path):
    out, plot = tmp_path / "pushing.csv", tmp_path / "pushing.png"
    command = [sys.executable, "-m", "backend.cli", "sweep", "pushing", "--out", str(out), "--plot", str(plot)]
    command += ["--episodes", "1", "--hypotheses", "4", "--pairs", "3", "--workers", "1", "--model-dir", str(model_dir)]
    command += ["--grid", "evoi=0.1", "--grid", "uncertainty=1e9", "--grid", "random=0.5"]
    subprocess.run(command, check=True, capture_output=True)
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == PUSHING_CSV_COLUMNS
    assert [(r["method"], r["param"]) for r in rows] == [("evoi", "0.1"), ("uncertainty", "1e+09"), ("random", "0.5")]
    assert plot.stat().st_size > 0


RESULTS = Path(__file__).resolve().parents[3] / "analysis" / "results" / "pushing"


def committed_points() -> list:
    return read_points(RESULTS / "pushing.csv")


def test_results_are_committed_with_their_plot():
    points = committed_points()
    assert {p.method for p in points} == {"evoi", "uncertainty", "random"}
    assert (RESULTS / "pushing.png").stat().st_size > 0
    assert {p.param for p in points if p.method == "random"} == set(PAPER_PUSHING_GRIDS["random"])


def test_evoi_frontier_dominates_both_baselines():
    # At every baseline point's number of queries, EVOI's frontier scores at least as high within one
    # combined standard error (results README).
    points = committed_points()
    ours = [p for p in points if p.method == "evoi"]
    for baseline in ("uncertainty", "random"):
        violations = dominance_violations(ours, [p for p in points if p.method == baseline])
        assert violations == [], f"{baseline} beats EVOI beyond one SE at {violations}"


def test_shipped_policy_meets_the_success_bar():
    # The bar: the policy given the true goal succeeds on at least 70% of held-out goals.
    evaluation = read_manifest(PRETRAINED_DIR)["evaluation"]
    assert evaluation["episodes"] >= 500
    assert evaluation["success_rate"] >= 0.7


#: how far a regenerated mean score may fall from the committed one on another CPU: numpy's matrix products
#: go through OpenBLAS, whose kernel is chosen per CPU and rounds differently, and the pushing dynamics carry
#: a last-bit difference into the score. Measured for the row below: 0.31634 (Haswell and Zen kernels),
#: 0.31605 (Sandybridge), 0.3165 committed (written on another machine); its SE is 0.0384.
CROSS_CPU_SCORE_TOLERANCE = 2e-3


@pytest.mark.slow
def test_a_committed_row_regenerates_up_to_the_cpus_rounding():
    # Over a minute under load, on purpose: the committed row is 60 episodes, and a smaller run is not that row.
    # The committed sweep: 60 episodes, 24 goal hypotheses, M = 24 pairs, seed 0, library seed 1 (README).
    rows = {(p.method, p.param): p for p in committed_points()}
    expected = rows[("random", 0.111)]
    config = PushingSweepConfig(episodes=60, n_hypotheses=24, n_pairs=24)
    regenerated = run_pushing_point(config, "random", 0.111).point
    assert regenerated.mean_queries == pytest.approx(expected.mean_queries, abs=1e-4)  # the same questions
    assert regenerated.mean_score == pytest.approx(expected.mean_score, abs=CROSS_CPU_SCORE_TOLERANCE)


def test_a_point_is_exactly_reproducible_on_one_machine():
    # The same code path as the committed row's regeneration, at a size that costs a second.
    config = PushingSweepConfig(episodes=4, n_hypotheses=24, n_pairs=24)
    assert run_pushing_point(config, "random", 0.111) == run_pushing_point(config, "random", 0.111)


def test_with_the_originals_200_pairs_evoi_stays_above_both_baselines():
    # m200.csv: at each EVOI point's number of queries, neither baseline's frontier scores higher beyond one SE.
    points = read_points(RESULTS / "m200.csv")
    ours = [p for p in points if p.method == "evoi"]
    assert len(ours) == 2
    for baseline in ("uncertainty", "random"):
        others = [p for p in points if p.method == baseline]
        for point in ours:
            score, se = frontier_score_at(others, point.mean_queries)
            assert score <= point.mean_score + np.hypot(se, point.se_score), (baseline, point)
