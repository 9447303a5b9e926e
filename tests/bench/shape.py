"""The structure every benchmark's JSON has (docs/architecture.md), checked without reading any timing."""

from __future__ import annotations

import json
import math
from pathlib import Path

from backend.bench.report import BenchResult, write_result

CASE_KEYS = {"case", "ours", "baseline", "unit", "ratio"}


def written_document(result: BenchResult, out_dir: Path) -> dict:
    """The JSON document the benchmark writes, read back, after checking its form."""
    path = write_result(result, out_dir)
    assert path == out_dir / f"{result.name}.json"
    document = json.loads(path.read_text())
    assert set(document) == {"name", "machine", "baseline", "results"}
    assert document["name"] == result.name
    assert document["machine"] and document["baseline"]
    assert len(document["results"]) == len(result.cases)
    for row, case in zip(document["results"], result.cases, strict=True):
        assert set(row) == CASE_KEYS
        assert isinstance(row["case"], str) and row["case"]
        assert isinstance(row["unit"], str) and row["unit"]
        assert math.isfinite(row["ours"]) and math.isfinite(row["baseline"])
        assert row["ratio"] == case.ratio
    return document
