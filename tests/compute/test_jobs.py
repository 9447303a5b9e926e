"""run_jobs: results in job order on every engine, an interrupted run resumed from its cache (backend.compute.jobs)."""

from __future__ import annotations

import pytest

from backend.compute import Compute, run_jobs

CALLS: list[int] = []
"""The jobs :func:`square` computed in this process."""
STOP_AT: int | None = None
"""The job at which :func:`square` stops the run as Ctrl-C would."""


def square(job: int) -> int:
    CALLS.append(job)
    if job == STOP_AT:
        raise KeyboardInterrupt
    return job * job


def failing(job: int) -> int:
    if job == 2:
        raise ValueError("job 2 fails")
    return job


@pytest.fixture(autouse=True)
def _fresh_counters(monkeypatch):
    monkeypatch.setattr(f"{__name__}.CALLS", [])
    monkeypatch.setattr(f"{__name__}.STOP_AT", None)


def test_an_interrupted_run_resumes_with_the_missing_jobs_only(tmp_path, monkeypatch, capsys):
    compute = Compute(workers=1, cache_dir=tmp_path / "jobs")
    monkeypatch.setattr(f"{__name__}.STOP_AT", 4)
    with pytest.raises(KeyboardInterrupt):
        run_jobs(square, list(range(10)), compute)
    assert CALLS == [0, 1, 2, 3, 4]
    capsys.readouterr()

    monkeypatch.setattr(f"{__name__}.STOP_AT", None)
    CALLS.clear()
    assert run_jobs(square, list(range(10)), compute, desc="resumed") == [j * j for j in range(10)]
    assert CALLS == [4, 5, 6, 7, 8, 9]
    bar = capsys.readouterr().err
    assert "4/10" in bar and "10/10" in bar  # the progress bar counts the cached jobs

    CALLS.clear()
    assert run_jobs(square, list(range(10)), compute) == [j * j for j in range(10)]
    assert CALLS == []


def test_without_a_cache_every_job_runs_every_time(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert run_jobs(square, [3, 1, 2], Compute(workers=1)) == [9, 1, 4]
    assert CALLS == [3, 1, 2, 3, 1, 2]
    assert list(tmp_path.iterdir()) == []


def test_worker_processes_give_results_in_job_order_and_fill_the_cache(tmp_path):
    jobs = list(range(12))
    compute = Compute(workers=2, cache_dir=tmp_path / "jobs")
    assert run_jobs(square, jobs, compute) == [j * j for j in jobs]
    assert CALLS == []  # computed in the workers, not here
    assert run_jobs(square, jobs, compute) == [j * j for j in jobs]
    assert CALLS == []  # all from the cache: no worker started


def test_a_failing_job_fails_the_run_and_keeps_the_finished_ones(tmp_path):
    compute = Compute(workers=1, cache_dir=tmp_path / "jobs")
    with pytest.raises(ValueError, match="job 2 fails"):
        run_jobs(failing, [0, 1, 2, 3], compute)
    assert len(list((tmp_path / "jobs").rglob("*.pkl"))) == 2
