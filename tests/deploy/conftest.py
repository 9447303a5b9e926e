"""Fixtures of the deployment tests; ``scale`` tests run only with INTERJECT_SCALE=1 (``make scale-test``).

The scale test starts two servers, nginx and simulated participants on this machine for about a minute;
``make test`` (and so CI) leaves it out, and ``make scale-test`` runs it.
"""

from __future__ import annotations

import os

import pytest

from tests.server.conftest import database_url, dev_model_dir, postgres_url

__all__ = ["database_url", "dev_model_dir", "postgres_url"]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("INTERJECT_SCALE") == "1":
        return
    skip = pytest.mark.skip(reason="scale: run with INTERJECT_SCALE=1 (make scale-test)")
    for item in items:
        if "scale" in item.keywords and item.path.is_relative_to(os.path.dirname(__file__)):
            item.add_marker(skip)
