"""``[function(job) for job in jobs]`` on an engine, with finished results kept on disk.

The engine (local processes or a Dask cluster, :class:`~backend.compute.settings.Compute`) decides only
where a job runs: results come back in job order, and every job carries its own seeds, so a sweep's output
does not depend on the engine, the number of workers or the order in which jobs finish. With a cache, each
result is stored the moment it arrives and a rerun of the same jobs computes only the missing ones.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from contextlib import closing
from typing import Any, Generic, TypeVar, cast

from tqdm import tqdm

from backend.compute.cache import JobCache, job_key
from backend.compute.local import run_local
from backend.compute.settings import Compute
from backend.compute.signals import stop_on_signals
from backend.compute.threads import use_one_thread

Job = TypeVar("Job")
Result = TypeVar("Result")


class _Call(Generic[Job, Result]):
    """A picklable ``job -> function(job)`` on one thread (lambdas do not cross to spawned workers)."""

    def __init__(self, function: Callable[[Job], Result]) -> None:
        self.function = function

    def __call__(self, job: Job) -> Result:
        use_one_thread()
        return self.function(job)


def _engine(
    compute: Compute, call: Callable[[Any], Any], pending: list[tuple[int, Any]]
) -> Generator[tuple[int, Any], None, None]:
    if compute.scheduler:
        from backend.compute.cluster import run_cluster

        return run_cluster(call, pending, compute.scheduler)
    return run_local(call, pending, compute.workers)


def run_jobs(
    function: Callable[[Job], Result], jobs: Sequence[Job], compute: Compute | None = None, desc: str = "sweep"
) -> list[Result]:
    """``[function(job) for job in jobs]`` as ``compute`` says (default: local processes, one per core, no cache).

    ``function`` must be importable by name (a module-level function) for the workers, and deterministic
    given its job (its seeds inside the job) for cached results to stand in for computed ones.
    """
    compute = compute or Compute()
    cache = JobCache(compute.cache_dir) if compute.cache_dir is not None else None
    keys = [job_key(function, job) for job in jobs] if cache is not None else []
    results: list[Result | None] = [None] * len(jobs)
    pending = []
    for index, job in enumerate(jobs):
        found, result = cache.get(keys[index]) if cache is not None else (False, None)
        if found:
            results[index] = result
        else:
            pending.append((index, job))
    done = len(jobs) - len(pending)
    with (
        stop_on_signals() as stop_requested,
        tqdm(total=len(jobs), initial=done, desc=desc, unit="job") as progress,
        closing(_engine(compute, _Call(function), pending)) as finished,
    ):
        for index, result in finished:
            results[index] = result
            if cache is not None:
                cache.put(keys[index], result)
            progress.update()
            stop_requested()  # a stop whose exception was dropped ends the run here, one result later
        stop_requested()
    return cast(list[Result], results)
