"""Array forms of the scalar numpy calls highway-env's vehicle models make, equal to them element by element.

Stock highway-env calls ``np.sin``, ``np.cos``, ``np.tan``, ``np.arctan``, ``np.arcsin``, ``np.power`` and the
float ``%`` on one number at a time and ``np.dot`` on pairs of 2-vectors. The vectorised road
(:mod:`backend.envs.vectorroad`) makes the same calls on whole arrays, which is only exact if numpy computes each
element of an array the way it computes a lone scalar. That is not guaranteed: on CPUs with AVX-512 numpy may
route contiguous float64 arrays through SIMD approximations (SVML) that round differently from the C library a
scalar call falls back to, and ``np.dot`` goes to the BLAS kernel of the CPU, which may or may not fuse its
multiply-adds.

So every kernel here is *chosen on the machine it runs on*, the first time it is used. It evaluates a fixed
sample of arguments from the range the road uses, plus a wide random spread, three ways: the array call, the
``math`` module per element, and the stock call (numpy on each scalar). It then keeps the fastest form that
equals the stock call on every sample: the array call, else ``math`` per element, else numpy per element (the
stock call itself, exact by construction). When a SIMD path and a scalar libm path differ they differ on a
large share of arguments, so the sample (thousands of values per function) finds it; the equivalence tests of
the road (``tests/envs/test_vectorroad.py``) then check whole episodes against stock highway-env on the CPU at
hand. :func:`modes` reports the choice (the benchmark prints it).

Integer powers: numpy computes ``np.power(x, 2)`` of a scalar as ``x * x``, and so does the road (no kernel).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

#: sample size per kernel, per range (a realistic one and a wide one)
SAMPLE_SIZE = 2048
_SAMPLE_SEED = 20261217

Array = np.ndarray


def _sample(ranges: list[tuple[float, float]], extra: tuple[float, ...] = ()) -> Array:
    rng = np.random.default_rng(_SAMPLE_SEED)
    parts = [rng.uniform(low, high, SAMPLE_SIZE) for low, high in ranges]
    return np.concatenate([*parts, np.array(extra, dtype=np.float64)])


@dataclass
class UnaryKernel:
    """``numpy_func`` applied to an array, element for element as numpy applies it to a scalar."""

    name: str
    numpy_func: np.ufunc
    math_func: Callable[[float], float]
    sample: Array = field(repr=False)
    mode: str | None = None

    def __call__(self, x: Array) -> Array:
        if self.mode is None:
            self.mode = self._choose()
        if self.mode == "array":
            return self.numpy_func(x)
        if self.mode == "math":
            try:
                return np.array([self.math_func(v) for v in x.tolist()], dtype=np.float64)
            except (ValueError, OverflowError):  # math raises where numpy returns inf or nan
                pass
        return np.array([self.numpy_func(v) for v in x], dtype=np.float64)

    def _choose(self) -> str:
        stock = np.array([self.numpy_func(v) for v in self.sample], dtype=np.float64)
        if _same(self.numpy_func(self.sample), stock) and _short_arrays_agree(self.numpy_func, self.sample, stock):
            return "array"
        try:
            by_math = np.array([self.math_func(v) for v in self.sample.tolist()], dtype=np.float64)
        except (ValueError, OverflowError):
            return "scalar"
        return "math" if _same(by_math, stock) else "scalar"


@dataclass
class BinaryKernel:
    """``numpy_func(a, b)`` of two arrays, element for element as numpy computes it on two scalars."""

    name: str
    numpy_func: np.ufunc
    math_func: Callable[[float, float], float]
    first: Array = field(repr=False)
    second: Array = field(repr=False)
    mode: str | None = None

    def __call__(self, a: Array, b: Array) -> Array:
        if self.mode is None:
            self.mode = self._choose()
        if self.mode == "array":
            return self.numpy_func(a, b)
        if self.mode == "math":
            try:
                return np.array(list(map(self.math_func, a.tolist(), b.tolist())), dtype=np.float64)
            except (ValueError, OverflowError, ZeroDivisionError):
                pass
        return np.array([self.numpy_func(x, y) for x, y in zip(a, b, strict=True)], dtype=np.float64)

    def _choose(self) -> str:
        first, second = self.first, self.second
        stock = np.array([self.numpy_func(x, y) for x, y in zip(first, second, strict=True)], dtype=np.float64)
        if _same(self.numpy_func(first, second), stock):
            return "array"
        try:
            by_math = np.array(list(map(self.math_func, first.tolist(), second.tolist())), dtype=np.float64)
        except (ValueError, OverflowError, ZeroDivisionError):
            return "scalar"
        return "math" if _same(by_math, stock) else "scalar"


@dataclass
class DotKernel:
    """Row-wise ``np.dot`` of two (m, 2) arrays, as numpy computes it on each pair of 1-D 2-vectors."""

    mode: str | None = None
    name: str = "dot2"

    def __call__(self, a: Array, b: Array) -> Array:
        """``a`` and ``b`` are C-contiguous (m, 2) float64 arrays."""
        if self.mode is None:
            self.mode = self._choose()
        if self.mode == "array":
            return np.vecdot(a, b)
        return np.array([np.dot(x, y) for x, y in zip(a, b, strict=True)], dtype=np.float64)

    def _choose(self) -> str:
        rng = np.random.default_rng(_SAMPLE_SEED)
        a = np.ascontiguousarray(np.concatenate([rng.normal(0, 30, (SAMPLE_SIZE, 2)), rng.normal(0, 1, (64, 2))]))
        b = np.ascontiguousarray(np.concatenate([rng.normal(0, 1, (SAMPLE_SIZE, 2)), rng.normal(0, 1e-8, (64, 2))]))
        stock = np.array([np.dot(x, y) for x, y in zip(a, b, strict=True)], dtype=np.float64)
        return "array" if _same(np.vecdot(a, b), stock) else "scalar"


def _same(a: Array, b: Array) -> bool:
    """Bit-for-bit equal (NaNs of either sign equal, zeros compared with their sign)."""
    return a.shape == b.shape and bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


def _short_arrays_agree(func: np.ufunc, sample: Array, stock: Array) -> bool:
    """The array call on short arrays too (SIMD loops treat a tail shorter than a vector specially)."""
    return all(_same(func(sample[:size].copy()), stock[:size]) for size in (1, 2, 3, 5, 7, 9, 15, 17, 31, 51))


_HEADINGS = [(-0.6, 0.6), (-4.0, 4.0)]
sin = UnaryKernel("sin", np.sin, math.sin, _sample(_HEADINGS, (0.0, -0.0)))
cos = UnaryKernel("cos", np.cos, math.cos, _sample(_HEADINGS, (0.0, -0.0)))
tan = UnaryKernel("tan", np.tan, math.tan, _sample([(-1.05, 1.05), (-1.5, 1.5)], (0.0, -0.0)))
arctan = UnaryKernel("arctan", np.arctan, math.atan, _sample([(-0.6, 0.6), (-8.0, 8.0)], (0.0, -0.0)))
arcsin = UnaryKernel("arcsin", np.arcsin, math.asin, _sample([(-0.2, 0.2), (-1.0, 1.0)], (0.0, -0.0, 1.0, -1.0)))
power = BinaryKernel(
    "power",
    np.power,
    math.pow,
    _sample([(0.0, 1.6), (0.0, 40.0)], (0.0, 1.0)),
    _sample([(3.5, 4.5), (3.5, 4.5)], (4.0, 4.0)),
)
#: ``x % (2 * pi)`` of ``highway_env.utils.wrap_to_pi`` (Python's float ``%`` and numpy's agree: fmod, then the sign)
remainder = BinaryKernel(
    "remainder",
    np.remainder,
    lambda a, b: a % b,
    _sample([(-3.0, 9.0), (-40.0, 40.0)], (0.0, -0.0, np.pi, -np.pi)),
    np.full(2 * SAMPLE_SIZE + 4, 2 * np.pi),
)
dot2 = DotKernel()

KERNELS: tuple[UnaryKernel | BinaryKernel | DotKernel, ...] = (sin, cos, tan, arctan, arcsin, power, remainder, dot2)


def modes() -> dict[str, str]:
    """The form each kernel uses on this machine ("array", "math" or "scalar"), choosing any not yet chosen."""
    chosen = {}
    for kernel in KERNELS:
        if kernel.mode is None:
            kernel.mode = kernel._choose()
        chosen[kernel.name] = kernel.mode
    return chosen
