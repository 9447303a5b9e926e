"""The fast Kinematics observation equals stock highway-env's, and stays out of configurations it does not cover."""

from __future__ import annotations

import numpy as np
import pytest

from backend.envs.fastobs import FastKinematicObservation
from backend.envs.highway import PAPER_CONFIG, InterjectHighwayEnv


def _observation(**overrides) -> dict:
    return {**PAPER_CONFIG["observation"], **overrides}


@pytest.mark.parametrize(
    ("observation", "fast_path"),
    [
        (_observation(vehicles_count=8), True),  # more rows than cars ahead: zero rows appended
        (_observation(vehicles_count=2), True),
        (_observation(features=["presence", "x", "y", "vx", "vy", "heading"]), False),
        (_observation(order="shuffled"), False),
    ],
)
def test_observations_equal_stock(observation: dict, fast_path: bool) -> None:
    stock = InterjectHighwayEnv(config={"observation": observation}, fast=False)
    fast = InterjectHighwayEnv(config={"observation": observation}, fast=True)
    assert isinstance(fast.observation_type, FastKinematicObservation)
    assert fast.observation_type._applies() is fast_path
    obs_stock, _ = stock.reset(seed=11)
    obs_fast, _ = fast.reset(seed=11)
    assert np.array_equal(obs_stock, obs_fast)
    for action in (1, 0, 3):
        assert np.array_equal(stock.step(action)[0], fast.step(action)[0])
    assert fast.observation_type.features_range == stock.observation_type.features_range
