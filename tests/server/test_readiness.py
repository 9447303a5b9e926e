"""wait_until_healthy: returns once the health check answers, refuses a process that exits or never answers."""

from __future__ import annotations

import subprocess
import sys

import pytest

from backend.server.readiness import NotReadyError, wait_until_healthy
from tests.server.live import free_port

HEALTH_SERVER = """
import http.server, sys, time
time.sleep(0.5)  # not ready at once
class Health(http.server.BaseHTTPRequestHandler):
    def do_GET(self):
        self.send_response(200 if self.path == "/api/v1/health" else 404)
        self.end_headers()
    def log_message(self, *args):
        pass
http.server.HTTPServer(("127.0.0.1", int(sys.argv[1])), Health).serve_forever()
"""


def test_it_waits_for_the_health_check() -> None:
    port = free_port()
    process = subprocess.Popen([sys.executable, "-c", HEALTH_SERVER, str(port)])
    try:
        wait_until_healthy(f"http://127.0.0.1:{port}", process, timeout_s=30)
    finally:
        process.kill()
        process.wait()


def test_a_process_that_exits_is_not_waited_for() -> None:
    process = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    with pytest.raises(NotReadyError, match="exited with 3"):
        wait_until_healthy(f"http://127.0.0.1:{free_port()}", process, timeout_s=30)


def test_a_silent_process_times_out() -> None:
    process = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        with pytest.raises(NotReadyError, match="within 1 s"):
            wait_until_healthy(f"http://127.0.0.1:{free_port()}", process, timeout_s=1)
    finally:
        process.kill()
        process.wait()
