"""Shared fixtures: a seeded generator for every test that needs randomness."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, so every test run sees the same numbers."""
    return np.random.default_rng(20240611)
