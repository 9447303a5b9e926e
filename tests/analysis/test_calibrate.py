"""Calibration by bisection finds the parameter that asks the target number of queries."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.calibrate import bisect_parameter
from backend.server.protocol.loader import load_protocol


def test_bisection_on_a_decreasing_threshold_curve():
    # Queries fall with the threshold: 12 / (1 + log10(1 + c / 1e-3)); target 6 at c = 9e-3.
    def curve(c: float) -> float:
        return 12 / (1 + math.log10(1 + c / 1e-3))

    result = bisect_parameter(curve, "evoi", target=6.0, iterations=30)
    assert result.parameter == pytest.approx(9e-3, rel=1e-3)
    assert result.mean_queries == pytest.approx(6.0, abs=1e-3)
    assert len(result.tried) == 30


def test_bisection_on_an_increasing_probability_curve():
    result = bisect_parameter(lambda p: 40 * p, "random", target=8.0, iterations=20)
    assert result.parameter == pytest.approx(0.2, abs=1e-5)


def test_a_step_curve_returns_the_closest_point_tried():
    result = bisect_parameter(lambda c: 10.0 if c < 0.01 else 0.0, "uncertainty", target=4.0, iterations=12)
    assert result.mean_queries in (0.0, 10.0)
    assert result.parameter == pytest.approx(0.01, rel=0.05)


def test_bisection_stops_at_the_first_point_within_tolerance():
    calls: list[float] = []

    def curve(p: float) -> float:
        calls.append(p)
        return 40 * p

    result = bisect_parameter(curve, "random", target=8.0, iterations=30, tolerance=2.5)
    assert abs(result.mean_queries - 8.0) <= 2.5
    assert len(result.tried) == len(calls) < 30


def test_a_bracket_narrows_the_search_and_out_of_range_brackets_are_refused():
    tried: list[float] = []

    def curve(c: float) -> float:
        tried.append(c)
        return 12 / (1 + math.log10(1 + c / 1e-3))

    result = bisect_parameter(curve, "evoi", target=6.0, iterations=30, tolerance=0.01, bracket=(4e-3, 2e-2))
    assert result.parameter == pytest.approx(9e-3, rel=0.02)
    assert all(4e-3 < c < 2e-2 for c in tried)
    whole = bisect_parameter(curve, "evoi", target=6.0, iterations=30, tolerance=0.01)
    assert len(result.tried) < len(whole.tried)
    for bad in [(0.5, 0.2), (0.1, 0.1), (0.0, 0.5)]:  # empty, or below evoi's range
        with pytest.raises(ValueError, match="bracket"):
            bisect_parameter(curve, "evoi", target=6.0, bracket=bad)
    with pytest.raises(ValueError, match="bracket"):
        bisect_parameter(lambda p: 40 * p, "random", target=8.0, bracket=(0.1, 1.5))


DEMO = Path(__file__).resolve().parents[2] / "study_protocols" / "demo.yaml"


def calibrate_command(tmp_path: Path, *extra: str, source: Path = DEMO) -> tuple[Path, list[str]]:
    """A 3 s copy of a protocol (the demo's) and the command that calibrates it on a development network, fast."""
    from tests.devmodel import export_development_network

    model_dir = export_development_network(tmp_path / "dev_model", seed=2)
    protocol = tmp_path / source.name
    protocol.write_text(source.read_text().replace("duration_s: 20", "duration_s: 3"))
    command = [sys.executable, "-m", "backend.cli", "calibrate", "--protocol", str(protocol), "--target-queries", "1"]
    command += ["--episodes", "1", "--iterations", "2", "--hypotheses", "6", "--model-dir", str(model_dir), *extra]
    return protocol, command


def test_calibrate_command_rewrites_the_protocol(tmp_path):
    protocol, command = calibrate_command(tmp_path)  # the default expert: the study's bots
    subprocess.run(command, check=True, capture_output=True)
    before = load_protocol(DEMO).protocol
    after = load_protocol(protocol).protocol
    assert [c.id for c in after.conditions] == [c.id for c in before.conditions]
    assert any(a.parameter != b.parameter for a, b in zip(after.conditions, before.conditions, strict=True))


def test_calibrate_command_can_calibrate_one_condition_and_names_unknown_ones(tmp_path):
    protocol, command = calibrate_command(tmp_path, "--expert", "q")
    before = {c.id: c.parameter for c in load_protocol(protocol).protocol.conditions}
    subprocess.run([*command, "--condition", "random"], check=True, capture_output=True)
    after = {c.id: c.parameter for c in load_protocol(protocol).protocol.conditions}
    assert after["ours"] == before["ours"] and after["uncertainty"] == before["uncertainty"]
    assert after["random"] != before["random"]
    refused = subprocess.run([*command, "--condition", "nope"], capture_output=True, text=True)
    assert refused.returncode != 0
    assert "no condition nope" in refused.stderr
    assert {c.id: c.parameter for c in load_protocol(protocol).protocol.conditions} == after


def test_calibrate_blocks_simulates_the_protocols_blocks(tmp_path, monkeypatch):
    """--blocks: each simulated participant drives the condition's seeds, belief carried (in-process)."""
    from typer.testing import CliRunner

    import analysis.calibrate as calibration
    from backend.cli import app

    paper = DEMO.parent / "paper_driving_study.yaml"  # blocks of 5 drives
    protocol, command = calibrate_command(tmp_path, "--blocks", "--episodes", "2", "--dry-run", source=paper)
    simulations = []

    def recording(jobs, compute=None):
        simulations.extend(job[3] for job in jobs)
        return [calibration.CalibrationResult(job[0], 0.5, 1.0) for job in jobs]

    monkeypatch.setattr(calibration, "calibrate_conditions", recording)
    result = CliRunner().invoke(app, command[3:])
    assert result.exit_code == 0, result.output
    protocol_model = load_protocol(protocol).protocol
    assert len(simulations) == len(protocol_model.conditions) and protocol_model.episodes.per_condition == 5
    for index, simulation in enumerate(simulations):
        assert simulation.block_size == protocol_model.episodes.per_condition
        assert simulation.episodes == 2 * simulation.block_size
        assert list(simulation.scenario_seeds) == protocol_model.seeds_for(index)
        assert simulation.safety_steps == protocol_model.episodes.safety_filter_steps  # the study's robot
    assert "safety filter: " in result.output


def test_calibrate_command_refuses_a_bad_bracket_before_simulating(tmp_path):
    protocol, command = calibrate_command(tmp_path, "--condition", "random")
    before = protocol.read_text()
    for bad in ["0.5", "a,b", "0.1,2"]:  # one number, not numbers, beyond random's range
        refused = subprocess.run([*command, "--bracket", bad], capture_output=True, text=True)
        assert refused.returncode != 0 and "--bracket" in refused.stderr, refused.stderr
    assert protocol.read_text() == before


def test_calibrate_command_searches_inside_the_bracket(tmp_path):
    protocol, command = calibrate_command(tmp_path, "--condition", "random", "--bracket", "0.3,0.5")
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    assert "searching between 0.3 and 0.5" in done.stdout
    tried = [float(line.split("tried ")[1].split()[0]) for line in done.stderr.splitlines() if "random: tried " in line]
    assert tried and all(0.3 < value < 0.5 for value in tried)  # each evaluation reported as it ends
    chosen = {c.id: c.parameter for c in load_protocol(protocol).protocol.conditions}["random"]
    assert 0.3 < chosen < 0.5


def test_conditions_calibrated_in_rounds_are_each_conditions_own_bisection(tmp_path):
    """Every round evaluates all unfinished conditions together on the pool; each condition's search is the one
    it would be alone: the same values tried, the same choice, the same per-position counts."""
    from analysis.calibrate import calibrate_conditions, queries_by_position
    from analysis.sweeps.driving import DrivingSweepConfig, run_driving_point
    from backend.compute import Compute
    from tests.devmodel import export_development_network

    model_dir = export_development_network(tmp_path / "dev_model", seed=2)
    simulation = DrivingSweepConfig(episodes=4, n_hypotheses=8, duration=3, model_dir=model_dir, block_size=2)
    jobs = [
        ("random", 10.0, 1.5, simulation, 3, 0.0, None),  # uses all 3 evaluations
        ("evoi", 5.0, 1.0, simulation, 3, 10.0, (1e-4, 1e-1)),  # done after 1: any count is within 10
    ]
    rounds = calibrate_conditions(jobs, Compute(workers=1))
    assert [len(result.tried) for result in rounds] == [3, 1]
    for (method, beta, target, config, iterations, tolerance, bracket), result in zip(jobs, rounds, strict=True):
        alone = dataclasses.replace(config, beta=beta)
        search = bisect_parameter(
            lambda p, c=alone, m=method: run_driving_point(c, m, p).point.mean_queries,
            method,
            target,
            iterations,
            tolerance,
            bracket,
        )
        assert (result.method, result.parameter, result.mean_queries, result.tried) == (
            search.method,
            search.parameter,
            search.mean_queries,
            search.tried,
        )
        point = run_driving_point(alone, method, result.parameter)
        assert result.by_position == queries_by_position(point, 2)
