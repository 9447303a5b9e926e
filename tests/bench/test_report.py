"""The benchmarks' one JSON form and table, the ratio's direction, and the registry of benchmarks."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

from backend.bench import BENCHMARKS, run_benchmarks
from backend.bench.report import BenchCase, BenchResult, print_result, to_json
from tests.bench.shape import written_document

BENCH_DIR = Path(__file__).resolve().parents[2] / "backend" / "bench"


def test_the_ratio_is_above_one_when_ours_wins_for_costs_and_for_throughputs():
    assert BenchCase("cost", ours=2.0, baseline=8.0, unit="ms").ratio == 4.0
    assert BenchCase("throughput", ours=8.0, baseline=2.0, unit="sessions", higher_is_better=True).ratio == 4.0
    assert BenchCase("free", ours=0.0, baseline=1.0, unit="ms").ratio == float("inf")


def test_the_document_has_the_documented_keys_and_no_internal_flag(tmp_path):
    result = BenchResult(
        "example",
        "a baseline",
        [BenchCase("a", 1.0, 3.0, "ms"), BenchCase("b", 6.0, 2.0, "sessions", higher_is_better=True)],
    )
    document = written_document(result, tmp_path)
    assert [row["ratio"] for row in document["results"]] == [3.0, 3.0]
    assert "higher_is_better" not in json.dumps(to_json(result))


def test_the_table_names_every_case(capsys):
    print_result(BenchResult("example", "a baseline", [BenchCase("the only case", 1.0, 2.0, "ms")]))
    printed = capsys.readouterr().out
    assert "the only case" in printed and "2.00x" in printed


def test_every_benchmark_module_is_registered_and_has_a_run():
    modules = {path.stem for path in BENCH_DIR.glob("*.py")} - {"__init__", "report", "server"}  # two helpers
    assert set(BENCHMARKS) == modules
    for name, module in BENCHMARKS.items():
        assert module == f"backend.bench.{name}"
        assert callable(importlib.import_module(module).run)


def test_an_unknown_benchmark_is_refused_with_the_choices(tmp_path):
    with pytest.raises(SystemExit, match="unknown benchmark 'nope'; choose from decision, evoi"):
        run_benchmarks("nope", tmp_path)
    assert not list(tmp_path.iterdir())
