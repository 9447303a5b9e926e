"""Each exact-math kernel equals numpy's scalar call element by element, in whichever form it takes."""

from __future__ import annotations

import numpy as np
import pytest

from backend.envs import exactmath

UNARY = [exactmath.sin, exactmath.cos, exactmath.tan, exactmath.arctan, exactmath.arcsin]


def _bits(a: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(a), 0, a.view(np.int64))


@pytest.mark.parametrize("kernel", UNARY, ids=lambda k: k.name)
@pytest.mark.parametrize("mode", [None, "array", "math", "scalar"])
def test_unary_kernels_equal_the_scalar_call(kernel: exactmath.UnaryKernel, mode: str | None, rng) -> None:
    x = np.concatenate([np.clip(rng.normal(0, 0.3, 3000), -1, 1), rng.uniform(-1, 1, 3000)])
    stock = np.array([kernel.numpy_func(v) for v in x])
    forced = exactmath.UnaryKernel(kernel.name, kernel.numpy_func, kernel.math_func, kernel.sample, mode)
    if mode == "array" and forced._choose() != "array":
        # this CPU's array form was refused: the refusal must be justified by a real disagreement on the sample
        sample_stock = np.array([kernel.numpy_func(v) for v in kernel.sample])
        short_sizes = (1, 2, 3, 5, 7, 9, 15, 17, 31, 51)
        agree = np.array_equal(_bits(kernel.numpy_func(kernel.sample)), _bits(sample_stock)) and all(
            np.array_equal(_bits(kernel.numpy_func(kernel.sample[:n].copy())), _bits(sample_stock[:n]))
            for n in short_sizes
        )
        assert not agree, f"{kernel.name}: the array form agrees on its sample but was refused"
        return
    assert np.array_equal(_bits(forced(x)), _bits(stock))


@pytest.mark.parametrize("mode", [None, "math", "scalar"])
def test_power_and_remainder_equal_the_scalar_call(mode: str | None, rng) -> None:
    base, exponent = rng.uniform(0, 1.5, 4000), rng.uniform(3.5, 4.5, 4000)
    power = exactmath.BinaryKernel("power", np.power, exactmath.power.math_func, base[:10], exponent[:10], mode)
    assert np.array_equal(
        power(base, exponent), np.array([np.power(b, e) for b, e in zip(base, exponent, strict=True)])
    )
    angle, period = rng.uniform(-10, 10, 4000), np.full(4000, 2 * np.pi)
    remainder = exactmath.BinaryKernel("remainder", np.remainder, exactmath.remainder.math_func, angle, period, mode)
    assert np.array_equal(remainder(angle, period), np.array([np.float64(a) % (2 * np.pi) for a in angle]))


@pytest.mark.parametrize("mode", [None, "scalar"])
def test_row_dot_products_equal_np_dot(mode: str | None, rng) -> None:
    a, b = rng.normal(0, 20, (3000, 2)), rng.normal(0, 1, (3000, 2))
    assert np.array_equal(exactmath.DotKernel(mode)(a, b), np.array([np.dot(x, y) for x, y in zip(a, b, strict=True)]))


def test_math_form_falls_back_to_numpy_where_math_raises() -> None:
    kernel = exactmath.UnaryKernel("arcsin", np.arcsin, exactmath.arcsin.math_func, exactmath.arcsin.sample, "math")
    with np.errstate(invalid="ignore"):
        got = kernel(np.array([0.5, 2.0]))
    assert got[0] == np.arcsin(0.5) and np.isnan(got[1])


def test_modes_names_a_form_for_every_kernel() -> None:
    assert set(exactmath.modes().values()) <= {"array", "math", "scalar"}
    assert set(exactmath.modes()) == {kernel.name for kernel in exactmath.KERNELS}
