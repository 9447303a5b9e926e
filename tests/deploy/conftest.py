"""Fixtures of the deployment tests; ``scale`` tests run only with INTERJECT_SCALE=1 (``make scale-test``),
``image`` tests only with INTERJECT_IMAGE=1 (``make image-test``); tests/conftest.py switches them on.

The scale test starts two servers, nginx and simulated participants on this machine for about a minute;
the image tests need a Docker engine and the built image. ``make test`` leaves both out.
"""

from __future__ import annotations

from tests.server.conftest import database_url, dev_model_dir, postgres_url

__all__ = ["database_url", "dev_model_dir", "postgres_url"]
