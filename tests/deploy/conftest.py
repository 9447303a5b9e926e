"""Fixtures of the deployment tests; ``scale`` tests run only with INTERJECT_SCALE=1 (``make scale-test``),
``image`` tests only with INTERJECT_IMAGE=1 (``make image-test``).

The scale test starts two servers, nginx and simulated participants on this machine for about a minute;
the image tests need a Docker engine and the built image. ``make test`` leaves both out.
"""

from __future__ import annotations

import os

import pytest

from tests.server.conftest import database_url, dev_model_dir, postgres_url

__all__ = ["database_url", "dev_model_dir", "postgres_url"]


OPT_IN = {"scale": ("INTERJECT_SCALE", "make scale-test"), "image": ("INTERJECT_IMAGE", "make image-test")}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for marker, (variable, target) in OPT_IN.items():
        if os.environ.get(variable) == "1":
            continue
        skip = pytest.mark.skip(reason=f"{marker}: run with {variable}=1 ({target})")
        for item in items:
            if item.get_closest_marker(marker) and item.path.is_relative_to(os.path.dirname(__file__)):
                item.add_marker(skip)
