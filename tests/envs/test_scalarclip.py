"""The scalar clip gives numpy's answer, bit for bit and type for type; episodes with it equal stock ones."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.envs import scalarclip
from backend.envs.highway import InterjectHighwayEnv
from backend.envs.scalarclip import PATCHED_MODULES, scalar_clip, stock_clip

EDGES = [0.0, -0.0, 1.0, -1.0, 0.5, np.inf, -np.inf, np.nan, 1e-308, -5e-324, 2.0**53 + 1]
floats = st.one_of(st.sampled_from(EDGES), st.floats(allow_nan=True, allow_infinity=True, width=64))
ints = st.integers(min_value=-(2**62), max_value=2**62)
scalars = st.one_of(floats, ints, floats.map(np.float64), ints.map(np.int64))


def assert_same(fast, reference) -> None:
    assert type(fast) is type(reference)
    if np.isnan(reference):
        assert np.isnan(fast)
    else:
        assert fast == reference and np.signbit(fast) == np.signbit(reference)


@settings(max_examples=3000, deadline=None)
@given(scalars, scalars, scalars)
def test_scalar_clip_equals_numpy(a, low, high) -> None:
    with np.errstate(invalid="ignore"):
        assert_same(scalar_clip(a, low, high), np.clip(a, low, high))


@pytest.mark.parametrize(
    ("a", "low", "high"),
    [(-0.0, 0.0, 1.0), (0.0, -1, -0.0), (2.0, 1, 0), (-1.0, 1, 0), (3, 0, 2), (np.int64(-4), 0, 2), (3, 0.0, 2)],
)
def test_ties_reversed_bounds_and_mixed_types(a, low, high) -> None:
    assert_same(scalar_clip(a, low, high), np.clip(a, low, high))


def test_anything_but_plain_scalars_goes_to_numpy() -> None:
    values = np.array([-2.0, 0.3, 5.0])
    np.testing.assert_array_equal(scalar_clip(values, 0, 1), [0.0, 0.3, 1.0])
    out = np.empty(3)
    assert scalar_clip(values, 0, 1, out=out) is out
    assert type(scalar_clip(np.float32(2.0), 0, 1)) is np.float32
    assert np.isnan(scalar_clip(0.5, np.nan, 1.0))


def test_install_and_stock_clip_swap_the_vehicle_modules_numpy() -> None:
    modules = [importlib.import_module(name) for name in PATCHED_MODULES]
    assert scalarclip.installed() and all(m.np.clip is scalar_clip for m in modules)
    assert all(m.np.sqrt is np.sqrt and m.np.ndarray is np.ndarray for m in modules)  # the rest is numpy's
    with stock_clip():
        assert not scalarclip.installed() and all(m.np is np for m in modules)
    assert scalarclip.installed()


def test_a_fast_env_runs_the_scalar_clip_and_a_stock_env_does_not(monkeypatch) -> None:
    calls = []

    def counting(*args, **kwargs):
        calls.append(args)
        return scalar_clip(*args, **kwargs)

    monkeypatch.setattr(scalarclip._FAST_NUMPY, "clip", counting)
    for fast in (False, True):
        env = InterjectHighwayEnv(fast=fast)
        env.reset(seed=3)
        env.step(1)
        assert bool(calls) == fast
