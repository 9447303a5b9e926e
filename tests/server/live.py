"""A real ``interject serve`` process on a loopback port, which tests can stop, SIGKILL and restart."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from backend.server.db.engine import Database
from backend.server.readiness import NotReadyError, wait_until_healthy
from backend.server.settings import PROJECT_ROOT
from tests.server.conftest import ADMIN_TOKEN


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class LiveServer:
    """One server (restartable on the same port and database)."""

    protocol_file: Path
    database_url: str
    var_dir: Path
    model_dir: Path
    log: Path
    port: int = field(default_factory=free_port)
    env: dict[str, str] = field(default_factory=dict)
    process: subprocess.Popen | None = None
    database: Database | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 90) -> None:
        env = {
            **os.environ,
            "INTERJECT_VAR_DIR": str(self.var_dir),
            "INTERJECT_ADMIN_TOKEN": ADMIN_TOKEN,
            "INTERJECT_MODEL_DIR": str(self.model_dir),
            "INTERJECT_EPISODE_WORKERS": "2",
            **self.env,
        }
        command = [sys.executable, "-m", "backend.cli", "serve", "--protocol", str(self.protocol_file)]
        command += ["--db", self.database_url, "--port", str(self.port)]
        with self.log.open("ab") as output:
            self.process = subprocess.Popen(command, cwd=PROJECT_ROOT, env=env, stdout=output, stderr=subprocess.STDOUT)
        try:
            wait_until_healthy(self.url, self.process, timeout_s)
        except NotReadyError as exc:
            raise RuntimeError(f"{exc}:\n{self.log.read_text()}") from exc
        if self.database is None:
            self.database = Database(self.database_url)

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs (leases stay taken, workers lose their parent)."""
        assert self.process is not None
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.database is not None:
            self.database.dispose()
            self.database = None
