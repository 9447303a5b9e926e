"""Run independent jobs (sweep points, calibrations, evaluations) locally or on a Dask cluster, and keep
numerical libraries on one thread per process.

- :func:`run_jobs` maps a function over jobs on the engine a :class:`Compute` names, results in job order,
  finished results cached on disk (:mod:`backend.compute.jobs`, :mod:`backend.compute.cache`).
- :mod:`backend.compute.local` (worker processes that die with their sweep) and
  :mod:`backend.compute.cluster` (Dask distributed, by scheduler address) are the engines.
- :class:`ComputeSettings` reads ``INTERJECT_SCHEDULER`` and ``INTERJECT_JOB_CACHE_DIR`` for the CLI.
- :func:`use_one_thread` limits BLAS and torch to one thread (:mod:`backend.compute.threads`).

How to run a sweep on a cluster: docs/cluster.md.
"""

from backend.compute.cache import JobCache, code_fingerprint, job_key
from backend.compute.errors import CodeMismatchError, ComputeError, SchedulerUnreachableError
from backend.compute.jobs import run_jobs
from backend.compute.settings import Compute, ComputeSettings
from backend.compute.threads import use_one_thread

__all__ = [
    "CodeMismatchError",
    "Compute",
    "ComputeError",
    "ComputeSettings",
    "JobCache",
    "SchedulerUnreachableError",
    "code_fingerprint",
    "job_key",
    "run_jobs",
    "use_one_thread",
]
