"""A stopped run leaves no worker behind (backend.compute.local, backend.compute.signals).

Each case starts jobs on two local worker processes, waits until a job has finished, stops the run the way a
person (Ctrl-C), a scheduler (SIGTERM) or a crash (the parent killed outright) would, and checks that every
process the run started is gone. Before, a SIGTERM killed the parent alone and its pool workers kept
computing. The SIGTERM case runs a real ``interject sweep gridworld``; the others run cheap jobs
(:mod:`tests.compute.sleeper`) on the same engine.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from tests.compute.processes import started, wait_for

pytestmark = pytest.mark.timeout(180)

SWEEP = ["-m", "backend.cli", "sweep", "gridworld", "--map", "empty", "--episodes", "50", "--workers", "2"]
NAPS = ["-m", "tests.compute.sleeper"]


def spawned_workers(parent: psutil.Process) -> list[psutil.Process]:
    try:
        return [p for p in parent.children() if "multiprocessing.spawn" in " ".join(p.cmdline())]
    except psutil.NoSuchProcess:
        return []


def _as_from_a_terminal() -> None:
    """Ctrl-C's default disposition in the child, as a command typed in a terminal has it. A process started
    in the background by a non-interactive shell inherits SIGINT ignored (bash does that for ``cmd &``), and
    so do its children: a test run launched that way would otherwise start a sweep that cannot hear Ctrl-C
    (it did, twice, in this session's fresh-clone CI runs)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def stop_mid_run(command: list[str], cache: Path, how: str, log: Path) -> tuple[int, list[psutil.Process]]:
    """Start ``command``, stop it ``how`` once a job is cached; its exit code and what it left running."""
    env = {**os.environ, "INTERJECT_JOB_CACHE_DIR": str(cache)}
    with (
        log.open("wb") as err,
        started(command, env=env, stdout=subprocess.DEVNULL, stderr=err, preexec_fn=_as_from_a_terminal) as run,
    ):
        parent = psutil.Process(run.pid)
        wait_for(lambda: len(spawned_workers(parent)) == 2, 120, "two pool workers")
        wait_for(lambda: any(cache.rglob("*.pkl")), 120, "a finished job")
        everything = parent.children(recursive=True)  # the workers and multiprocessing's resource tracker
        assert run.poll() is None, "the run finished before it was stopped"
        if how == "SIGTERM":
            run.send_signal(signal.SIGTERM)
        elif how == "Ctrl-C":
            os.killpg(run.pid, signal.SIGINT)  # a terminal sends it to the whole foreground group
        else:
            run.kill()
        code = run.wait(timeout=60)
        _, alive = psutil.wait_procs(everything, timeout=30)
    return code, alive


def test_sigterm_of_a_sweep_ends_its_workers(tmp_path):
    out = ["--out", str(tmp_path / "sweep.csv")]
    code, alive = stop_mid_run([sys.executable, *SWEEP, *out], tmp_path / "jobs", "SIGTERM", tmp_path / "err")
    assert alive == [], f"SIGTERM left {[p.pid for p in alive]} running"
    assert code == 128 + signal.SIGTERM
    assert not (tmp_path / "sweep.csv").exists()


STOPS = [("SIGTERM", 128 + signal.SIGTERM), ("Ctrl-C", -signal.SIGINT), ("lost parent", -signal.SIGKILL)]
"""How a run is stopped, and the exit code each gives (Python dies of an uncaught KeyboardInterrupt by SIGINT)."""


@pytest.mark.parametrize(("how", "expected"), STOPS)
def test_every_way_of_stopping_ends_the_workers(tmp_path, how, expected):
    cache = tmp_path / "jobs"
    code, alive = stop_mid_run([sys.executable, *NAPS, str(cache)], cache, how, tmp_path / "err")
    assert alive == [], f"{how} left {[p.pid for p in alive]} running"
    assert code == expected, (tmp_path / "err").read_text()[-2000:]
    assert 0 < len(list(cache.rglob("*.pkl"))) < 200
