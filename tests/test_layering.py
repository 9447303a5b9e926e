"""The layering of docs/architecture.md, read from every module's imports (the syntax tree, not a run).

The querying core imports numpy and the standard library only; imports flow one way, querying <- envs <-
agent <- models <- server; analysis imports everything but the server; the benchmarks may import the
server; the CLI sits on top and nothing imports it. Imports inside functions and under TYPE_CHECKING count
like the others: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("backend", "models", "analysis")

QUERYING, COMPUTE, ENVS, AGENT = "backend.querying", "backend.compute", "backend.envs", "backend.agent"
MODELS, SERVER, BENCH, CLI, ANALYSIS = "models", "backend.server", "backend.bench", "backend.cli", "analysis"
CORE = {QUERYING, COMPUTE}

ALLOWED: dict[str, set[str]] = {
    QUERYING: set(),
    COMPUTE: set(),
    ENVS: CORE,
    AGENT: CORE | {ENVS},
    MODELS: CORE | {ENVS, AGENT},
    SERVER: CORE | {ENVS, AGENT, MODELS},
    ANALYSIS: CORE | {ENVS, AGENT, MODELS},
    BENCH: CORE | {ENVS, AGENT, MODELS, SERVER},
    CLI: CORE | {ENVS, AGENT, MODELS, SERVER, BENCH, ANALYSIS},
}
"""The layers each layer may import (besides itself)."""

QUERYING_THIRD_PARTY = {"numpy"}
"""What the querying core may import beyond the standard library and itself."""


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name of this project, or None for anything else."""
    parts = module.split(".")
    if parts[0] in (MODELS, ANALYSIS):
        return parts[0]
    if parts[0] == "backend" and len(parts) > 1 and f"backend.{parts[1]}" in ALLOWED:
        return f"backend.{parts[1]}"
    return None


def imported_modules(source: str, module: str, is_package: bool) -> Iterator[tuple[int, str]]:
    """(line, absolute dotted name) of every import in ``source``, relative ones resolved."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            yield node.lineno, name


def layering_violations(source: str, module: str, is_package: bool = False) -> list[str]:
    """Every import of ``module`` that the layering forbids, as ``"module:line: reason"``."""
    layer = layer_of(module)
    if layer is None:
        return []
    problems = []
    for line, name in imported_modules(source, module, is_package):
        target = layer_of(name)
        top = name.split(".")[0]
        where = f"{module}:{line}"
        if target is not None and target != layer and target not in ALLOWED[layer]:
            problems.append(f"{where}: {layer} may not import {target} ({name})")
        elif (
            layer == QUERYING
            and target is None
            and top != "__future__"
            and top not in sys.stdlib_module_names
            and top not in QUERYING_THIRD_PARTY
        ):
            problems.append(f"{where}: the querying core imports numpy only, not {name}")
    return problems


def project_modules() -> Iterator[tuple[Path, str, bool]]:
    """(path, dotted name, is a package's __init__) of every module of the three packages."""
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            is_package = parts[-1] == "__init__"
            yield path, ".".join(parts[:-1] if is_package else parts), is_package


def test_every_module_keeps_to_the_layering():
    problems = []
    for path, module, is_package in project_modules():
        problems += layering_violations(path.read_text(encoding="utf-8"), module, is_package)
    assert problems == []


def test_every_layer_of_the_project_is_named():
    layers = {layer_of(module) for _, module, _ in project_modules()}
    assert layers - {None} == set(ALLOWED)
    unnamed = [m for _, m, _ in project_modules() if layer_of(m) is None and m not in ("backend", *PACKAGES)]
    assert unnamed == [], "a new top-level module needs a place in ALLOWED (and in docs/architecture.md)"


def test_the_rules_bite_on_a_querying_module_that_reaches_up():
    source = "import torch\nfrom backend.envs.highway import InterjectHighwayEnv\nimport numpy as np\nimport math\n"
    assert layering_violations(source, "backend.querying.fixture") == [
        "backend.querying.fixture:1: the querying core imports numpy only, not torch",
        "backend.querying.fixture:2: backend.querying may not import backend.envs (backend.envs.highway)",
    ]


def test_the_rules_bite_on_analysis_importing_the_server_even_lazily():
    source = "def run():\n    from backend.server.app import create_app\n    return create_app\n"
    assert layering_violations(source, "analysis.fixture") == [
        "analysis.fixture:2: analysis may not import backend.server (backend.server.app)"
    ]


def test_the_rules_bite_on_a_relative_import_and_on_the_cli():
    assert layering_violations("from ..server import app\n", "backend.envs.fixture") == [
        "backend.envs.fixture:1: backend.envs may not import backend.server (backend.server)"
    ]
    assert layering_violations("from backend.cli import app\n", "backend.server.fixture") == [
        "backend.server.fixture:1: backend.server may not import backend.cli (backend.cli)"
    ]
