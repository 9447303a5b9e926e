"""Job keys and the on-disk result cache (backend.compute.cache)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.sweeps.gridworld import GridSweepConfig
from backend.compute import Compute, cache, use_one_thread
from backend.compute.cache import JobCache, code_fingerprint, job_key

KEY_OF_A_JOB = (
    "from pathlib import Path\n"
    "from backend.compute import Compute, job_key, use_one_thread\n"
    "job = (Compute(2, None, Path('/var/jobs')), frozenset({'evoi', 'random', 'uncertainty'}), {'b': 1.5, 'a': 2})\n"
    "print(job_key(use_one_thread, job))\n"
)


def test_a_key_is_the_same_in_every_process_whatever_the_hash_seed():
    # str hashes (and so the order of a set of strings) differ between these processes
    keys = {
        subprocess.run(
            [sys.executable, "-c", KEY_OF_A_JOB],
            env={**os.environ, "PYTHONHASHSEED": seed},
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        for seed in ("1", "2")
    }
    job = (Compute(2, None, Path("/var/jobs")), frozenset({"uncertainty", "random", "evoi"}), {"b": 1.5, "a": 2})
    assert keys == {job_key(use_one_thread, job)}


def test_a_key_changes_with_the_job_and_the_function():
    from analysis.sweeps.gridworld import run_episode, run_point

    job = (GridSweepConfig("maze", episodes=3), "evoi", 0.01)
    keys = {
        job_key(run_point, job),
        job_key(run_point, (GridSweepConfig("maze", episodes=4), "evoi", 0.01)),
        job_key(run_point, (GridSweepConfig("maze", episodes=3), "evoi", 0.011)),
        job_key(run_episode, job),
    }
    assert len(keys) == 4
    assert job_key(run_point, (GridSweepConfig("maze", episodes=3), "evoi", 0.01)) == job_key(run_point, job)


def test_the_fingerprint_follows_the_source(tmp_path, monkeypatch):
    package = tmp_path / "fixturepkg"
    package.mkdir()
    (package / "__init__.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cache, "SOURCE_PACKAGES", ("fixturepkg",))
    code_fingerprint.cache_clear()
    try:
        before = code_fingerprint()
        (package / "__init__.py").write_text("VALUE = 2\n")
        code_fingerprint.cache_clear()
        assert code_fingerprint() != before
    finally:
        code_fingerprint.cache_clear()


def test_the_cache_returns_what_was_stored_and_misses_the_rest(tmp_path):
    store = JobCache(tmp_path / "jobs")
    assert store.get("ab" * 32) == (False, None)
    assert len(store) == 0
    store.put("ab" * 32, {"score": 1.5})
    assert store.get("ab" * 32) == (True, {"score": 1.5})
    assert len(store) == 1
    assert [p.name for p in (tmp_path / "jobs").rglob("*") if p.is_file()] == ["ab" * 32 + ".pkl"]


@pytest.mark.parametrize("content", [b"", b"not a pickle"])
def test_an_unreadable_result_is_computed_again(tmp_path, content):
    store = JobCache(tmp_path)
    store.put("cd" * 32, 1)
    (tmp_path / "cd" / f"{'cd' * 32}.pkl").write_bytes(content)
    assert store.get("cd" * 32) == (False, None)
