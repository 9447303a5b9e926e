"""Shared fixtures of the environment tests; ``expensive`` tests run only with INTERJECT_EXPENSIVE=1."""

from __future__ import annotations

import os

import numpy as np
import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("INTERJECT_EXPENSIVE") == "1":
        return
    skip = pytest.mark.skip(reason="expensive: run with INTERJECT_EXPENSIVE=1 (make test-expensive)")
    for item in items:
        if "expensive" in item.keywords and item.path.is_relative_to(os.path.dirname(__file__)):
            item.add_marker(skip)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240607)
