"""A real ``interject serve`` process on a loopback port, which tests can stop, SIGKILL and restart."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from backend.server.db.engine import Database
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
        deadline = time.monotonic() + timeout_s
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited with {self.process.returncode}:\n{self.log.read_text()}")
            try:
                if httpx.get(f"{self.url}/api/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"server did not answer within {timeout_s} s:\n{self.log.read_text()}")
            time.sleep(0.2)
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
