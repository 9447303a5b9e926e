"""A sweep on a real Dask cluster on loopback, one worker killed mid-run (backend.compute.cluster).

A scheduler and two single-threaded worker processes (the ``dask`` command line, bound to 127.0.0.1) run
``interject sweep gridworld --scheduler``; once the client has cached a few points one worker is SIGKILLed,
the scheduler gives its jobs to the other, and the CSVs must equal a local run's byte for byte.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest

from analysis.compare import episodes_path
from analysis.sweeps.gridworld import GridSweepConfig, run_gridworld_sweep
from backend.compute import CodeMismatchError, Compute, SchedulerUnreachableError, cluster, run_jobs
from backend.compute.cluster import _Checked
from tests.compute.processes import started, wait_for

pytestmark = pytest.mark.timeout(300)

CONFIG = GridSweepConfig("empty", episodes=20)
EVERY = 20
"""Every 20th parameter of the paper's grids: 25 points with the references, a few seconds of work."""
DASK = [sys.executable, "-m", "dask"]


def sweep_command(out: Path, scheduler: str) -> list[str]:
    command = [sys.executable, "-m", "backend.cli", "sweep", "gridworld", "--map", CONFIG.map_name]
    return [
        *command,
        "--episodes",
        str(CONFIG.episodes),
        "--every",
        str(EVERY),
        "--out",
        str(out),
        "--scheduler",
        scheduler,
    ]


def dask_worker(scheduler_file: Path, name: str, folder: Path) -> list[str]:
    command = [*DASK, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1", "--no-nanny"]
    command += ["--host", "127.0.0.1", "--no-dashboard", "--name", name, "--death-timeout", "60"]
    return [*command, "--local-directory", str(folder / name)]


def test_a_sweep_on_a_cluster_that_loses_a_worker_writes_the_local_csv(tmp_path):
    file, cache = tmp_path / "scheduler.json", tmp_path / "jobs"
    scheduler = [
        *DASK,
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        "--no-dashboard",
        "--scheduler-file",
        str(file),
    ]
    local, remote = tmp_path / "local" / "empty.csv", tmp_path / "remote" / "empty.csv"
    log = {name: tmp_path / f"{name}.log" for name in ("scheduler", "w1", "w2", "sweep")}
    with ExitStack() as stack:
        err = {name: stack.enter_context(path.open("wb")) for name, path in log.items()}
        stack.enter_context(started(scheduler, stderr=err["scheduler"]))
        first = stack.enter_context(started(dask_worker(file, "w1", tmp_path), stderr=err["w1"], cwd=tmp_path))
        second = stack.enter_context(started(dask_worker(file, "w2", tmp_path), stderr=err["w2"], cwd=tmp_path))

        run_gridworld_sweep(CONFIG, local, compute=Compute(workers=1), every=EVERY)  # while the cluster starts
        wait_for(lambda: all(b"Registered to" in log[name].read_bytes() for name in ("w1", "w2")), 120, "two workers")
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")

        env = {**os.environ, "INTERJECT_JOB_CACHE_DIR": str(cache)}
        run = stack.enter_context(
            started(sweep_command(remote, address), env=env, stdout=subprocess.DEVNULL, stderr=err["sweep"])
        )
        wait_for(lambda: len(list(cache.rglob("*.pkl"))) >= 2 or run.poll() is not None, 180, "two points")
        done_at_kill = len(list(cache.rglob("*.pkl")))
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
        assert run.wait(timeout=180) == 0, log["sweep"].read_text()[-3000:]
        assert second.poll() is None

    assert done_at_kill < 25, "the sweep finished before the worker was killed"
    assert len(list(cache.rglob("*.pkl"))) == 25
    assert remote.read_bytes() == local.read_bytes()
    assert episodes_path(remote).read_bytes() == episodes_path(local).read_bytes()


def test_an_address_without_a_scheduler_is_a_clear_error(monkeypatch):
    import socket

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1)  # the client retries until then

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(SchedulerUnreachableError, match=f"tcp://127.0.0.1:{port}"):
        run_jobs(abs, [1], Compute(scheduler=f"tcp://127.0.0.1:{port}"))


def test_a_worker_with_other_source_refuses_the_job():
    with pytest.raises(CodeMismatchError):
        _Checked(abs, "the source of another commit")(-1)
    assert _Checked(abs, __import__("backend.compute").compute.code_fingerprint())(-1) == 1
