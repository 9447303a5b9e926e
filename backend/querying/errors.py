"""Errors raised by the querying core.

::

    QueryingError
    ├── ShapeError        arrays of the wrong shape or length
    └── ValueRangeError   probabilities, precisions or thresholds out of range
"""

from __future__ import annotations


class QueryingError(ValueError):
    """Base class of every error the querying core raises on bad input."""


class ShapeError(QueryingError):
    """An array argument does not have the shape the contract asks for."""


class ValueRangeError(QueryingError):
    """A numeric argument lies outside its allowed range."""
