"""Keep numerical libraries on one thread per process.

OpenBLAS (behind numpy) and torch start one thread per core by default. On a shared 2-core machine a
multi-threaded product waits for its slowest thread, which the other processes (simulation workers,
training, the web server) keep busy: a Q-library pass that takes 0.6 ms on one thread took 12 ms with two.
Processes that own one core each (simulation workers, sweep workers, benchmarks of one-core latency) call
:func:`use_one_thread` once at start.
"""

from __future__ import annotations

import sys

from threadpoolctl import threadpool_limits

_limits: object | None = None


def use_one_thread() -> None:
    """Limit BLAS (and torch, if it is imported) to a single thread for the rest of this process."""
    global _limits
    if _limits is None:
        _limits = threadpool_limits(limits=1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
