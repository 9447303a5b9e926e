"""Shared fixtures and the opt-in test groups.

``make test`` runs everything but two groups that cost minutes each:

- ``expensive`` tests run only with ``INTERJECT_EXPENSIVE=1`` (``make test-expensive``: every one of them, for a
  local run before a change to the road, the models or the committed results). Those also marked
  ``ci_subset`` are the fixed part of them that CI runs (``make test-ci-subset``): enough to catch a broken
  fast path or a committed result that no longer regenerates, at a fraction of the cost.
- ``scale`` tests run only with ``INTERJECT_SCALE=1`` (``make scale-test``).
- ``image`` tests run only with ``INTERJECT_IMAGE=1`` (``make image-test``: they need a Docker engine).

A test belongs to a group by its marker (``get_closest_marker``), never by a name in its path.

Commands that a test runs keep their job cache (``INTERJECT_JOB_CACHE_DIR``, docs/cluster.md) in a folder of
the test session, never in the checkout's ``var/jobs``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import pytest

OPT_IN_GROUPS = {
    "expensive": ("INTERJECT_EXPENSIVE", "make test-expensive"),
    "scale": ("INTERJECT_SCALE", "make scale-test"),
    "image": ("INTERJECT_IMAGE", "make image-test"),
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for marker, (variable, command) in OPT_IN_GROUPS.items():
        if os.environ.get(variable) == "1":
            continue
        skip = pytest.mark.skip(reason=f"{marker}: run with {variable}=1 ({command})")
        for item in items:
            if item.get_closest_marker(marker) is not None:
                item.add_marker(skip)


@pytest.fixture(autouse=True, scope="session")
def _session_job_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    previous = os.environ.get("INTERJECT_JOB_CACHE_DIR")
    os.environ["INTERJECT_JOB_CACHE_DIR"] = str(tmp_path_factory.mktemp("job-cache"))
    yield
    if previous is None:
        del os.environ["INTERJECT_JOB_CACHE_DIR"]
    else:
        os.environ["INTERJECT_JOB_CACHE_DIR"] = previous


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, so every test run sees the same numbers."""
    return np.random.default_rng(20240611)
