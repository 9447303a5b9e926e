"""Errors raised by the environments on bad input.

::

    EnvError
    ├── TaskError       a task vector or stated preference out of its documented range
    └── SnapshotError   a snapshot restored into an environment it was not taken from
"""

from __future__ import annotations


class EnvError(ValueError):
    """Base class of every error the environments raise on bad input."""


class TaskError(EnvError):
    """A task (omega) or a participant's stated preference lies outside its documented range."""


class SnapshotError(EnvError):
    """A snapshot does not fit the environment it is restored into."""
