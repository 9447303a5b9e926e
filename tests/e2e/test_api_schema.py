"""The browser's typed client is generated from the committed OpenAPI document: it must be the server's.

When this fails, the API changed: run ``npm run api`` in ``frontend/`` (it rewrites
``frontend/src/api/openapi.json`` and ``schema.d.ts``; the frontend's own test checks the second against
the first) and commit both.
"""

from __future__ import annotations

import importlib.util
import json
from types import ModuleType

from backend.server.settings import PROJECT_ROOT

SCRIPT = PROJECT_ROOT / "frontend" / "scripts" / "openapi.py"


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("frontend_openapi_script", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_openapi_document_is_the_servers():
    script = _script()
    committed = script.DOCUMENT.read_text(encoding="utf-8")
    current = script.openapi_text()
    assert json.loads(committed) == json.loads(current), "stale frontend/src/api/openapi.json: run `npm run api`"
    assert committed == current, "frontend/src/api/openapi.json is not in the script's format: run `npm run api`"
