"""``python -m backend.cli``: the same command line as ``interject``."""

from backend.cli import app

app()
