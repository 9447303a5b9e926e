"""Jobs in local worker processes that never outlive the sweep that started them.

A ``spawn`` pool (fresh interpreters: no forked torch or BLAS state). Three ways a sweep ends early, and
what makes each one end its workers:

- Ctrl-C (SIGINT reaches the whole process group): workers ignore it, the parent's KeyboardInterrupt leaves
  the pool's ``with`` block, which terminates them.
- SIGTERM of the parent: :func:`backend.compute.signals.stop_on_signals` turns it into ``SystemExit``, with
  the same effect (by default SIGTERM killed the parent alone and left its workers computing); it also
  makes sure neither exception is lost where the handler's raise lands in a finaliser.
- The parent killed outright (SIGKILL, a crash): each worker watches its parent's pid from a thread and
  exits within :data:`PARENT_POLL_S` of losing it.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Generator, Sequence
from typing import Any

PARENT_POLL_S = 0.5
"""How often a worker checks that its parent is alive [s]."""


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)  # the sweep is gone; nothing here is worth finishing or flushing


def _start_worker(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), name="orphan-watch", daemon=True).start()


class _Indexed:
    """``(index, job) -> (index, call(job))``: unordered completion keeps each result's place."""

    def __init__(self, call: Callable[[Any], Any]) -> None:
        self.call = call

    def __call__(self, item: tuple[int, Any]) -> tuple[int, Any]:
        index, job = item
        return index, self.call(job)


def run_local(
    call: Callable[[Any], Any], pending: Sequence[tuple[int, Any]], workers: int
) -> Generator[tuple[int, Any], None, None]:
    """``(index, call(job))`` for every pending job as each finishes, in at most ``workers`` processes
    (0: one per core; 1: in this process, in order)."""
    workers = min(workers or os.cpu_count() or 1, len(pending))
    if workers <= 1:
        for index, job in pending:
            yield index, call(job)
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=_start_worker, initargs=(os.getpid(),)) as pool:
        yield from pool.imap_unordered(_Indexed(call), pending)
