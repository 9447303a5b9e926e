"""The one JSON form every benchmark writes, and its printed table."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table


@dataclass(frozen=True)
class BenchCase:
    """One measured case: ``ratio`` is baseline / ours for costs and ours / baseline for throughputs."""

    case: str
    ours: float
    baseline: float
    unit: str
    higher_is_better: bool = False

    @property
    def ratio(self) -> float:
        """Above 1 always means ours wins."""
        if self.higher_is_better:
            return self.ours / self.baseline if self.baseline else float("inf")
        return self.baseline / self.ours if self.ours else float("inf")


@dataclass(frozen=True)
class BenchResult:
    """A benchmark's cases, with a note on what the baseline is."""

    name: str
    baseline: str
    cases: list[BenchCase] = field(default_factory=list)


def machine_description() -> str:
    """A short description of the machine the numbers came from."""
    import os

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def to_json(result: BenchResult) -> dict:
    """The JSON document of docs/architecture.md for one benchmark."""
    cases = []
    for case in result.cases:
        row = asdict(case)
        row.pop("higher_is_better")
        row["ratio"] = case.ratio
        cases.append(row)
    return {"name": result.name, "machine": machine_description(), "baseline": result.baseline, "results": cases}


def write_result(result: BenchResult, out_dir: Path) -> Path:
    """Write ``out_dir/<name>.json`` and return its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{result.name}.json"
    path.write_text(json.dumps(to_json(result), indent=2) + "\n")
    return path


def print_result(result: BenchResult) -> None:
    """Print the benchmark as a table."""
    table = Table(title=f"{result.name} (baseline: {result.baseline})")
    for column in ("case", "ours", "baseline", "unit", "ratio"):
        table.add_column(column, justify="left" if column == "case" else "right")
    for case in result.cases:
        table.add_row(case.case, f"{case.ours:.4g}", f"{case.baseline:.4g}", case.unit, f"{case.ratio:.2f}x")
    Console().print(table)
