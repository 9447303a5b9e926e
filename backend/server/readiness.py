"""Waiting for a started server (or the proxy in front of it) to answer its health check.

The bench, the tests, the scale test and the deployment checks all start a process and must not talk to it
before it serves; one helper says how, so a change to the health route or its timing is made once.
"""

from __future__ import annotations

import subprocess
import time

import httpx

HEALTH_PATH = "/api/v1/health"


class NotReadyError(RuntimeError):
    """The process exited, or did not answer its health check in time."""


def wait_until_healthy(url: str, process: subprocess.Popen, timeout_s: float, poll_s: float = 0.2) -> None:
    """Return once ``url`` + :data:`HEALTH_PATH` answers 200; raise :class:`NotReadyError` if ``process`` exits
    first or ``timeout_s`` passes (the caller adds its log to the message)."""
    deadline = time.monotonic() + timeout_s
    while True:
        if process.poll() is not None:
            raise NotReadyError(f"the process exited with {process.returncode} before {url} answered")
        try:
            if httpx.get(f"{url}{HEALTH_PATH}", timeout=1).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise NotReadyError(f"{url} did not answer its health check within {timeout_s:g} s")
        time.sleep(poll_s)
