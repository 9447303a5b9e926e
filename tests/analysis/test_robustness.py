"""The robustness grid: every cell on the same drives, gains against the never-asking drives, honest intervals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.robustness import (
    Condition,
    clustered_mean_ci,
    crash_interval,
    method_differences,
    plot_robustness,
    robustness_table,
    run_grid,
    teacher_grid,
)
from analysis.sweeps.driving import DrivingSweepConfig, expert_config, run_driving_point
from analysis.teacher import Teacher
from backend.compute import Compute
from tests.devmodel import export_development_network


def test_the_grid_is_the_issue_s_teachers():
    teachers = teacher_grid(10.0)
    assert [(t.beta, t.mistake) for t in teachers] == [(b, m) for b in (5.0, 10.0, 20.0) for m in (0.0, 0.1, 0.2)]
    assert {t.answer_model for t in teachers} == {"outcome"}


def test_intervals_against_known_answers(rng):
    # 0 of 20 crashes: Wilson's upper bound is z^2 / (n + z^2) = 3.8415 / 23.8415
    low, high = crash_interval(0, 20)
    assert low == pytest.approx(0.0, abs=1e-12) and high == pytest.approx(3.841459 / 23.841459, rel=1e-5)
    gains = rng.normal(1.0, 2.0, 400)
    mean, lo, hi = clustered_mean_ci(gains, np.arange(gains.size), np.random.default_rng(0))
    se = gains.std(ddof=1) / np.sqrt(gains.size)
    assert mean == pytest.approx(gains.mean())
    assert lo == pytest.approx(mean - 1.96 * se, abs=0.25 * se) and hi == pytest.approx(mean + 1.96 * se, abs=0.25 * se)
    assert clustered_mean_ci(np.zeros(5), np.arange(5), np.random.default_rng(0)) == (0.0, 0.0, 0.0)


def test_intervals_resample_participants_not_drives(rng):
    # 80 participants whose 5 drives are alike: the interval is that of 80 units, sqrt(5) wider than 400 drives'
    per_participant = rng.normal(1.0, 2.0, 80)
    values, participants = np.repeat(per_participant, 5), np.repeat(np.arange(80), 5)
    mean, lo, hi = clustered_mean_ci(values, participants, np.random.default_rng(0))
    se = per_participant.std(ddof=1) / np.sqrt(per_participant.size)
    assert mean == pytest.approx(per_participant.mean())
    assert lo == pytest.approx(mean - 1.96 * se, abs=0.25 * se) and hi == pytest.approx(mean + 1.96 * se, abs=0.25 * se)
    _, drive_lo, drive_hi = clustered_mean_ci(values, np.arange(values.size), np.random.default_rng(0))
    assert (hi - lo) / (drive_hi - drive_lo) == pytest.approx(np.sqrt(5), rel=0.15)
    assert np.isnan(clustered_mean_ci(np.array([]), np.array([]), np.random.default_rng(0))[0])


def test_cells_share_the_drives_and_compare_with_never_asking(tmp_path):
    model = export_development_network(tmp_path / "model", seed=0, hidden=32)
    simulation = DrivingSweepConfig(
        episodes=4,
        n_hypotheses=8,
        duration=3,
        model_dir=model,
        block_size=2,
        scenario_seeds=(3, 4),
        **expert_config("bot"),
    )
    teachers = [Teacher(beta=10.0), Teacher(beta=10.0, mistake=0.2)]
    grid = run_grid(simulation, [Condition("random", 1.0)], teachers, compute=Compute(workers=1))
    table = robustness_table(grid)
    assert len(table) == 1 + 2
    never = table.iloc[0]
    assert never["method"] == "never" and never["gain"] == 0.0 and never["queries"] == 0.0
    # a cell is the plain sweep point on the same drives, answered by that teacher
    random_clean = table[(table["method"] == "random") & (table["mistake"] == 0.0)].iloc[0]
    direct = run_driving_point(dataclasses.replace(simulation, teacher=teachers[0]), "random", 1.0)
    assert random_clean["score"] == pytest.approx(direct.point.mean_score)
    assert random_clean["gain"] == pytest.approx(direct.point.mean_score - never["score"])
    assert (table["crash_low"] <= table["crash_rate"]).all() and (table["crash_rate"] <= table["crash_high"]).all()
    assert (table["gain_low"] <= table["gain"] + 1e-12).all() and (table["gain"] <= table["gain_high"] + 1e-12).all()
    assert (table["participants"] == 2).all()
    for measure, low, high in [
        ("lane_adherence", "lane_low", "lane_high"),
        ("speed_nonadherence", "speed_low", "speed_high"),
    ]:
        defined = table[measure].notna()
        assert (table.loc[defined, low] <= table.loc[defined, measure] + 1e-12).all()
        assert (table.loc[defined, measure] <= table.loc[defined, high] + 1e-12).all()
    assert plot_robustness(table, tmp_path / "robustness.png").stat().st_size > 0
    # the paired differences: random minus never asking in score is the table's gain, on the same drives
    differences = method_differences(grid, "random")
    assert set(differences["baseline"]) == {"never"} and len(differences) == 2 * 3
    score = differences[(differences["measure"] == "score") & (differences["mistake"] == 0.0)].iloc[0]
    assert score["difference"] == pytest.approx(random_clean["gain"]) and score["participants"] == 2
    measured = differences.dropna(subset=["difference"])  # a measure no participant of this tiny grid has
    assert (measured["low"] <= measured["difference"] + 1e-12).all()
    assert (measured["difference"] <= measured["high"] + 1e-12).all()
    with pytest.raises(ValueError, match="no 'evoi' cell"):
        method_differences(grid, "evoi")
