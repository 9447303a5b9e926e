"""An exact fast path for the scalar ``np.clip`` calls of highway-env's vehicle models.

A vehicle's IDM acceleration, MOBIL lane choice and steering controller clip a handful of plain numbers at
every 15 Hz sub-step; on the paper's highway that is about 2,800 ``np.clip`` calls per policy step, and each
goes through numpy's array dispatch (``fromnumeric._wrapfunc`` -> ``ndarray.clip`` -> ``_methods._clip``),
about a fifth of a simulation worker's CPU. For scalars the same answer is two comparisons:

* ``np.clip(x, lo, hi)`` is ``minimum(maximum(x, lo), hi)``: ``x`` wins a tie with ``lo`` and the inner result
  wins a tie with ``hi`` (which decides the sign of a zero), ``hi`` wins when ``lo > hi``, and a NaN ``x``
  comes out as NaN; :func:`scalar_clip` does exactly that;
* the result has numpy's type: ``np.float64`` when any argument is a float, ``np.int64`` when all are ints.

Anything else (arrays, NaN bounds, other dtypes, ``out=`` and keyword arguments) goes to ``np.clip`` itself.
:func:`install` gives highway-env's ``vehicle.behavior`` and ``vehicle.controller`` modules a copy of the
numpy namespace whose ``clip`` is :func:`scalar_clip` (``backend.envs.highway`` does on import; numpy itself
is untouched); :func:`stock_clip` puts numpy back for a block, for exactness tests and the stock baselines.
"""

from __future__ import annotations

import importlib
import types
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

_FLOATS = (float, np.float64)
_INTS = (int, np.int64)
_NUMBERS = _FLOATS + _INTS

#: the highway-env modules whose ``np.clip`` calls are scalar ones
PATCHED_MODULES = ("highway_env.vehicle.behavior", "highway_env.vehicle.controller")


def scalar_clip(a, a_min, a_max, *args, **kwargs):
    """``np.clip(a, a_min, a_max)``, computed without numpy's dispatch when all three are plain scalars."""
    kind_a, kind_min, kind_max = type(a), type(a_min), type(a_max)
    if args or kwargs or kind_a not in _NUMBERS or kind_min not in _NUMBERS or kind_max not in _NUMBERS:
        return np.clip(a, a_min, a_max, *args, **kwargs)
    if kind_a in _INTS and kind_min in _INTS and kind_max in _INTS:
        low_bounded = a_min if a_min > a else a
        return np.int64(a_max if a_max < low_bounded else low_bounded)
    x, low, high = float(a), float(a_min), float(a_max)
    if low != low or high != high:  # a NaN bound: numpy's own NaN rules
        return np.clip(a, a_min, a_max)
    low_bounded = low if low > x else x
    return np.float64(high if high < low_bounded else low_bounded)


def _numpy_with_scalar_clip() -> types.ModuleType:
    namespace = types.ModuleType("numpy", np.__doc__)
    namespace.__dict__.update(np.__dict__)
    vars(namespace)["clip"] = scalar_clip  # a module's globals: mypy checks attribute writes against numpy's
    return namespace


_FAST_NUMPY = _numpy_with_scalar_clip()


def _set_numpy(namespace: types.ModuleType) -> None:
    for name in PATCHED_MODULES:
        vars(importlib.import_module(name))["np"] = namespace


def install() -> None:
    """Let highway-env's vehicle models clip scalars with :func:`scalar_clip`."""
    _set_numpy(_FAST_NUMPY)


def installed() -> bool:
    """Whether :func:`install` is in effect."""
    return all(importlib.import_module(name).np is _FAST_NUMPY for name in PATCHED_MODULES)


@contextmanager
def stock_clip() -> Iterator[None]:
    """Stock highway-env's ``np.clip`` inside the block (the previous state after it)."""
    was_installed = installed()
    _set_numpy(np)
    try:
        yield
    finally:
        if was_installed:
            install()
