"""A real ``interject serve`` process for a benchmark: its own folder, SQLite file and free loopback port,
the configured driving Q-library, stopped afterwards."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

from backend.server.readiness import NotReadyError, wait_until_healthy
from backend.server.settings import PROJECT_ROOT, Settings


def free_port() -> int:
    """A loopback port nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class BenchServer:
    """``interject serve`` with ``protocol`` (YAML text) in ``folder``; ``env`` adds settings."""

    def __init__(self, folder: Path, protocol: str, env: Mapping[str, str] | None = None) -> None:
        self.folder = folder
        self.port = free_port()
        path = folder / "bench.yaml"
        path.write_text(protocol)
        environment = {
            **os.environ,
            "INTERJECT_VAR_DIR": str(folder / "var"),
            "INTERJECT_MODEL_DIR": str(Settings().model_dir),
            **(env or {}),
        }
        command = [sys.executable, "-m", "backend.cli", "serve", "--protocol", str(path), "--port", str(self.port)]
        command += ["--db", f"sqlite:///{folder / 'bench.sqlite3'}"]
        self.log = (folder / "server.log").open("wb")
        self.process = subprocess.Popen(
            command, cwd=PROJECT_ROOT, env=environment, stdout=self.log, stderr=subprocess.STDOUT
        )
        try:
            wait_until_healthy(self.url, self.process, timeout_s=120)
        except NotReadyError as exc:
            self.stop()
            raise SystemExit(f"bench server: {exc}\n{(folder / 'server.log').read_text()}") from exc

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.close()
