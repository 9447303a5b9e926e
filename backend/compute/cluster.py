"""Jobs on a Dask distributed cluster, by the scheduler's address.

Every machine's workers must have this project installed at the same commit: a job carries its function by
qualified name, and the first job on a worker whose source differs from the client's fails
(:class:`CodeMismatchError`) instead of computing something else. Results travel back to the client, which
alone writes the cache, so the workers need no shared disk.

A worker lost mid-run costs only its running jobs, which the scheduler gives to the others. When the client
stops (an exception, Ctrl-C, SIGTERM) it cancels its futures and disconnects; a client that vanishes is
dropped by the scheduler, which forgets its tasks the same way. Either way queued jobs never start; a job
already running on a worker thread finishes (Python threads cannot be stopped) and its result is dropped.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from typing import Any

from backend.compute.cache import code_fingerprint
from backend.compute.errors import CodeMismatchError, SchedulerUnreachableError

CONNECT_TIMEOUT_S = 30
"""How long the client waits for the scheduler to answer [s]."""


class _Checked:
    """``call(job)``, after checking that the worker's source is the client's."""

    def __init__(self, call: Callable[[Any], Any], fingerprint: str) -> None:
        self.call = call
        self.fingerprint = fingerprint

    def __call__(self, job: Any) -> Any:
        if code_fingerprint() != self.fingerprint:
            raise CodeMismatchError("this worker runs other project source than the client; install the same commit")
        return self.call(job)


def run_cluster(
    call: Callable[[Any], Any], pending: Sequence[tuple[int, Any]], address: str
) -> Generator[tuple[int, Any], None, None]:
    """``(index, call(job))`` for every pending job as each finishes on the cluster at ``address``."""
    from distributed import Client, as_completed

    if not pending:
        return
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SchedulerUnreachableError(f"no Dask scheduler answers at {address}: {exc}") from exc
    futures = []
    try:
        task = _Checked(call, code_fingerprint())
        futures = [client.submit(task, job, pure=False) for _, job in pending]
        index_of = {future.key: index for future, (index, _) in zip(futures, pending, strict=True)}
        for future in as_completed(futures, loop=client.loop):
            result = future.result()
            future.release()
            yield index_of[future.key], result
    finally:
        if futures:
            client.cancel(futures)
        client.close()
