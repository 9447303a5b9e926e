"""The fast lane markings draw the very pixels highway-env's own code draws."""

from __future__ import annotations

import numpy as np
import pygame
import pytest
from highway_env.road.graphics import LaneGraphics, WorldSurface
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane

from backend.envs.fastroad import CachedStraightLane
from backend.envs.highway import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER, InterjectHighwayEnv
from backend.envs.lanegraphics import fast_draw_stripes, stock_lane_graphics

STRIPED = (LineType.STRIPED, LineType.CONTINUOUS_LINE)


def _draw(lane, origin: np.ndarray, scaling: float) -> np.ndarray:
    surface = WorldSurface((300, 120), 0, pygame.Surface((300, 120)))
    surface.fill((100, 100, 100))
    surface.origin, surface.scaling = origin, scaling
    LaneGraphics.display(lane, surface)
    return pygame.surfarray.array3d(surface)


LANES = {
    "straight": StraightLane([0.0, 4.0], [500.0, 4.0], line_types=STRIPED),
    "cached straight": CachedStraightLane([0.0, 8.0], [300.0, 8.0], line_types=(LineType.CONTINUOUS, LineType.STRIPED)),
    "tilted": StraightLane([-20.0, -3.0], [200.0, 60.0], width=3.7, line_types=STRIPED),
    "sine": SineLane([0.0, 0.0], [400.0, 0.0], amplitude=2.0, pulsation=0.05, phase=0.3, line_types=STRIPED),
    "circular": CircularLane([50.0, 50.0], 40.0, 0.0, np.pi, line_types=STRIPED),
}


@pytest.mark.parametrize("name", list(LANES))
def test_every_lane_kind_draws_the_stock_pixels_from_any_view(name: str) -> None:
    rng = np.random.default_rng(7)
    assert LaneGraphics.__dict__["draw_stripes"].__func__ is fast_draw_stripes  # installed by backend.envs.highway
    views_with_markings = 0
    for _ in range(25):
        # views around a point of the lane or up to 30 m past its ends, zoomed in and out; stripes leave the view
        # on both sides (negative pixel coordinates must truncate toward zero, as int() does)
        lane = LANES[name]
        scaling = float(rng.uniform(2.0, 9.0))
        point = lane.position(float(rng.uniform(-30.0, lane.length + 30.0)), 0.0)
        origin = point - rng.uniform(0.0, 1.0, 2) * np.array([300.0, 120.0]) / scaling
        fast = _draw(LANES[name], origin, scaling)
        with stock_lane_graphics():
            stock = _draw(LANES[name], origin, scaling)
        np.testing.assert_array_equal(fast, stock)
        views_with_markings += int((fast != 100).any())
    assert views_with_markings >= 15  # the comparison saw markings, not only empty views


def test_rendered_episodes_are_pixel_identical_to_stock() -> None:
    fast = InterjectHighwayEnv(render_mode="rgb_array", capture_frames=True)
    stock = InterjectHighwayEnv(render_mode="rgb_array", capture_frames=True, fast=False)  # stock road and drawing
    actions = [IDLE, LANE_LEFT, FASTER, LANE_RIGHT, SLOWER, IDLE]
    for seed in (0, 5):
        fast.reset(seed=seed)
        stock.reset(seed=seed)
        for action in actions:
            fast.step(action)
            stock.step(action)
            assert len(fast.frames) == len(stock.frames) == 15
            for ours, theirs in zip(fast.frames, stock.frames, strict=True):
                np.testing.assert_array_equal(ours, theirs)
    assert LaneGraphics.__dict__["draw_stripes"].__func__ is fast_draw_stripes  # the stock env put it back


def test_the_stock_functions_come_back_inside_the_block_and_leave_after_it() -> None:
    installed = dict(LaneGraphics.__dict__)
    with stock_lane_graphics():
        assert LaneGraphics.__dict__["draw_stripes"] is not installed["draw_stripes"]
        assert LaneGraphics.__dict__["striped_line"] is not installed["striped_line"]
    assert LaneGraphics.__dict__["draw_stripes"] is installed["draw_stripes"]
    assert LaneGraphics.__dict__["striped_line"] is installed["striped_line"]
