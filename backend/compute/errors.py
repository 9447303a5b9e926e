"""The compute layer's errors: one root, so a caller can catch what running jobs can raise.

::

    ComputeError
    ├── SchedulerUnreachableError   no Dask scheduler answers at the address given
    └── CodeMismatchError           a cluster worker runs other project source than the client
"""

from __future__ import annotations


class ComputeError(Exception):
    """Jobs could not run as asked."""


class SchedulerUnreachableError(ComputeError):
    """No scheduler answered at the address given."""


class CodeMismatchError(ComputeError):
    """A cluster worker's project source differs from the client's (a result would come from other code)."""
