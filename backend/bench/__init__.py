"""Benchmarks run by ``make bench``: each compares against a baseline in the same run.

Each benchmark module exposes ``run() -> BenchResult``; results are printed as a table and written to
``var/bench/<name>.json`` in the form of docs/architecture.md.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from backend.bench.report import BenchResult, print_result, write_result

#: benchmark name -> module under backend.bench that defines ``run()``
BENCHMARKS: dict[str, str] = {
    "evoi": "backend.bench.evoi",
    "decision": "backend.bench.decision",
    "road": "backend.bench.road",
    "sessions": "backend.bench.sessions",
    "network": "backend.bench.network",
    "training": "backend.bench.training",
}


def run_benchmarks(name: str | None, out_dir: Path) -> list[BenchResult]:
    """Run one benchmark (by name) or all of them, print and write each result."""
    if name is not None and name not in BENCHMARKS:
        raise SystemExit(f"unknown benchmark {name!r}; choose from {', '.join(sorted(BENCHMARKS))}")
    names = [name] if name else list(BENCHMARKS)
    results = []
    for bench_name in names:
        module = importlib.import_module(BENCHMARKS[bench_name])
        result: BenchResult = module.run()
        print_result(result)
        write_result(result, out_dir)
        results.append(result)
    return results
