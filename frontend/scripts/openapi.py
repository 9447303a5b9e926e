"""Write the study server's OpenAPI document to frontend/src/api/openapi.json (or check that it is current).

The browser's typed client is generated from this file (``npm run api``), so it must change whenever the
server's API does; ``tests/e2e/test_api_schema.py`` fails when it is stale. The app is built against a
throw-away SQLite database in a temporary folder, so running this touches nothing of the checkout's data.

    .venv/bin/python frontend/scripts/openapi.py           # rewrite the committed document
    .venv/bin/python frontend/scripts/openapi.py --check   # exit 1 if it differs from the server's
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCUMENT = ROOT / "frontend" / "src" / "api" / "openapi.json"


def openapi_text() -> str:
    """The server's OpenAPI document as stable, indented JSON."""
    sys.path.insert(0, str(ROOT))
    from backend.server.app import create_app
    from backend.server.settings import Settings

    with tempfile.TemporaryDirectory(prefix="interject-openapi-") as folder:
        settings = Settings(
            var_dir=Path(folder),
            database_url=f"sqlite:///{folder}/openapi.sqlite3",
            admin_token=secrets.token_urlsafe(32),
        )
        app = create_app(settings)
        document = app.openapi()
        app.state.interject.db.dispose()
    return json.dumps(document, indent=2, ensure_ascii=False) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with the committed document")
    args = parser.parse_args()
    text = openapi_text()
    if args.check:
        current = DOCUMENT.read_text(encoding="utf-8") if DOCUMENT.is_file() else ""
        if current != text:
            print(f"{DOCUMENT.relative_to(ROOT)} is stale: run `npm run api` in frontend/", file=sys.stderr)
            return 1
        return 0
    DOCUMENT.write_text(text, encoding="utf-8")
    print(f"wrote {DOCUMENT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
