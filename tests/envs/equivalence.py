"""The check both fast roads pass: a whole episode equals stock highway-env after every sub-step."""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env.road.road import Road

from backend.envs.fastroad import FastRoad
from backend.envs.highway import InterjectHighwayEnv

ALL_SEEDS = tuple(range(100))
#: The part of the 100 seeds that CI runs (``ci_subset``): five seeds spread over the range, a different traffic
#: draw each (with the default suite's two, seven per road), enough to catch a fast path that breaks on an
#: ordinary episode and half of what ten cost CI; every seed runs in ``make test-expensive``, which is the check
#: to run before changing the road.
CI_SEEDS = ALL_SEEDS[4::20]  # 4, 24, 44, 64, 84
STEPS = 40  # policy steps = simulated seconds of the paper's episode


class ScalarFastEnv(InterjectHighwayEnv):
    """The env with the scalar fast road (the one the vectorised road is built on and falls back to)."""

    FAST_ROAD = FastRoad


def decision_state(road: Road) -> list[tuple[Any, ...]]:
    """What a vehicle carries from one sub-step to the next beyond the traffic state: the inputs of its next
    decision (lane indices, target speed, lane-change timer, last command, pending impact)."""
    return [
        (
            v.lane_index,
            getattr(v, "target_lane_index", None),
            getattr(v, "target_speed", None),
            getattr(v, "timer", None),
            v.action,
            None if v.impact is None else v.impact.tolist(),
            v.crashed,
        )
        for v in road.vehicles
    ]


def assert_episodes_equal(seed: int, fast: InterjectHighwayEnv, steps: int = STEPS) -> None:
    """Random actions for ``steps`` s (on past a crash): every vehicle after every sub-step (position, heading,
    speed, crash flag, lane and target lane), every vehicle's decision state after every policy step, the
    observations and rewards all equal stock highway-env's."""
    stock = InterjectHighwayEnv(fast=False, record_traffic=True)
    fast.record_traffic = True
    obs_stock, _ = stock.reset(seed=seed)
    obs_fast, _ = fast.reset(seed=seed)
    assert type(stock.road) is Road and type(fast.road) is fast.FAST_ROAD
    assert np.array_equal(obs_stock, obs_fast)
    actions = np.random.default_rng(seed).integers(5, size=steps)
    for step, action in enumerate(actions):
        out_stock = stock.step(int(action))
        out_fast = fast.step(int(action))
        assert len(stock.traffic) == len(fast.traffic) == 15
        for sub_step, (a, b) in enumerate(zip(stock.traffic, fast.traffic, strict=True)):
            assert np.array_equal(a, b), f"seed {seed}, step {step}, sub-step {sub_step}"
        assert decision_state(stock.road) == decision_state(fast.road), f"seed {seed}, step {step}"
        assert np.array_equal(out_stock[0], out_fast[0])
        assert out_stock[1:4] == out_fast[1:4]
        assert out_stock[4]["rewards"] == out_fast[4]["rewards"]
