"""Jobs for the stop tests: cheap to import in a spawned worker, slow enough to be stopped mid-run.

``python -m tests.compute.sleeper CACHE_DIR`` runs 200 of them on two local workers, caching each result.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from backend.compute import Compute, run_jobs

NAP_S = 0.2
"""How long each job takes [s]."""


def nap(job: int) -> int:
    time.sleep(NAP_S)
    return job


if __name__ == "__main__":
    run_jobs(nap, list(range(200)), Compute(workers=2, cache_dir=Path(sys.argv[1])), desc="naps")
