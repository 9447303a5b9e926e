"""Fixtures of the deployment tests; ``scale`` tests run only with INTERJECT_SCALE=1 (``make scale-test``,
tests/conftest.py).

The scale test starts two servers, nginx and simulated participants on this machine for about a minute;
``make test`` (and so CI) leaves it out, and ``make scale-test`` runs it.
"""

from __future__ import annotations

from tests.server.conftest import database_url, dev_model_dir, postgres_url

__all__ = ["database_url", "dev_model_dir", "postgres_url"]
