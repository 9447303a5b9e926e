"""Keep numerical libraries on one thread per process, and run independent jobs in such processes.

OpenBLAS (behind numpy) and torch start one thread per core by default. On a shared 2-core machine a
multi-threaded product waits for its slowest thread, which the other processes (simulation workers,
training, the web server) keep busy: a Q-library pass that takes 0.6 ms on one thread took 12 ms with two.
Processes that own one core each (simulation workers, sweep workers, benchmarks of one-core latency) call
:func:`use_one_thread` once at start.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from typing import Generic, TypeVar

from threadpoolctl import threadpool_limits
from tqdm import tqdm

_limits: object | None = None


def use_one_thread() -> None:
    """Limit BLAS (and torch, if it is imported) to a single thread for the rest of this process."""
    global _limits
    if _limits is None:
        _limits = threadpool_limits(limits=1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


Job = TypeVar("Job")
Result = TypeVar("Result")


def _one_thread_then(function: Callable[[Job], Result], job: Job) -> Result:
    use_one_thread()
    return function(job)


class _Call(Generic[Job, Result]):
    """A picklable ``job -> function(job)`` on one thread (lambdas do not cross to spawned workers)."""

    def __init__(self, function: Callable[[Job], Result]) -> None:
        self.function = function

    def __call__(self, job: Job) -> Result:
        return _one_thread_then(self.function, job)


def run_jobs(
    function: Callable[[Job], Result], jobs: Sequence[Job], workers: int = 0, desc: str = "sweep"
) -> list[Result]:
    """``[function(job) for job in jobs]``, in ``workers`` processes (0: one per core), results in job order.

    ``function`` must be importable by name (a module-level function) for the spawned workers.
    """
    workers = workers or os.cpu_count() or 1
    call = _Call(function)
    if workers == 1:
        return [call(job) for job in tqdm(jobs, desc=desc, unit="point")]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return list(tqdm(pool.imap(call, jobs), total=len(jobs), desc=desc, unit="point"))
