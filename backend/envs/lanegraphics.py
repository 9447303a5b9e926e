"""An exact fast path for drawing highway-env's lane markings.

Lane markings are most of what a frame costs on the paper's highway: a py-spy profile of a study server's
episode worker put 23% of its CPU in ``LaneGraphics.striped_line``, because each of the hundred or so stripes
of a line makes two ``Lane.position`` calls, two ``vec2pix`` and a ``pix``, each a few tiny numpy operations.
On a straight lane the same numbers come out of one vectorised computation:

* ``StraightLane.position(s, r)`` is ``start + s * direction + r * direction_lateral``; the vectorised form does
  the same float64 operations on every element in the same order, so it gives the same bits;
* ``WorldSurface.pix`` is ``int((x - origin) * scaling)``, a truncation toward zero, which ``np.trunc`` repeats;

and pygame then draws the same lines between the same integer end points with the same width. Lanes whose
``position`` is not the straight lane's (sine and circular lanes) keep the stock code. :func:`install` swaps the
fast ``draw_stripes`` into highway-env's ``LaneGraphics`` (``backend.envs.highway`` does on import);
:func:`stock_lane_graphics` puts the stock one back for a block, for exactness tests and benchmarks.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import pygame
from highway_env.road.graphics import LaneGraphics, WorldSurface
from highway_env.road.lane import AbstractLane, StraightLane

#: highway-env's own classmethods, kept before :func:`install` replaces them
_STOCK = {name: LaneGraphics.__dict__[name] for name in ("draw_stripes", "striped_line")}


def _stripe_pixels(lane: StraightLane, surface: WorldSurface, longitudinal: np.ndarray, lateral: np.ndarray):
    """Pixel end points ``vec2pix(lane.position(s, r))`` of every stripe, as a list of [x, y] int pairs."""
    world = lane.start + longitudinal[:, None] * lane.direction + lateral[:, None] * lane.direction_lateral
    return np.trunc((world - surface.origin) * surface.scaling).astype(np.int64).tolist()


def fast_draw_stripes(
    cls: type[LaneGraphics],
    lane: AbstractLane,
    surface: WorldSurface,
    starts: Sequence[float],
    ends: Sequence[float],
    lats: Sequence[float],
) -> None:
    """``LaneGraphics.draw_stripes`` with the stripe geometry of straight lanes computed in one go."""
    if type(lane).position is not StraightLane.position:
        _STOCK["draw_stripes"].__func__(cls, lane, surface, starts, ends, lats)
        return
    start_s = np.clip(starts, 0, lane.length)
    end_s = np.clip(ends, 0, lane.length)
    drawn = np.abs(start_s - end_s) > 0.5 * cls.STRIPE_LENGTH
    if not drawn.any():
        return
    lateral = np.asarray(lats, dtype=np.float64)[drawn]
    first = _stripe_pixels(lane, surface, start_s[drawn], lateral)
    last = _stripe_pixels(lane, surface, end_s[drawn], lateral)
    width = max(surface.pix(cls.STRIPE_WIDTH), 1)
    for start_pixel, end_pixel in zip(first, last, strict=True):
        pygame.draw.line(surface, surface.WHITE, start_pixel, end_pixel, width)


def fast_striped_line(
    cls: type[LaneGraphics],
    lane: AbstractLane,
    surface: WorldSurface,
    stripes_count: int,
    longitudinal: float,
    side: int,
) -> None:
    """``LaneGraphics.striped_line``: the same stripes, with a straight lane's constant width read once."""
    if type(lane).width_at is not StraightLane.width_at:
        _STOCK["striped_line"].__func__(cls, lane, surface, stripes_count, longitudinal, side)
        return
    starts = longitudinal + np.arange(stripes_count) * cls.STRIPE_SPACING
    ends = longitudinal + np.arange(stripes_count) * cls.STRIPE_SPACING + cls.STRIPE_LENGTH
    cls.draw_stripes(lane, surface, starts, ends, np.full(stripes_count, (side - 0.5) * lane.width))


_FAST = {"draw_stripes": classmethod(fast_draw_stripes), "striped_line": classmethod(fast_striped_line)}


def install() -> None:
    """Draw lane markings with the fast functions from now on, in this process."""
    for name, method in _FAST.items():
        setattr(LaneGraphics, name, method)


@contextmanager
def stock_lane_graphics() -> Iterator[None]:
    """Draw with highway-env's own functions inside the block (the reference for tests and benches)."""
    current = {name: LaneGraphics.__dict__[name] for name in _STOCK}
    for name, method in _STOCK.items():
        setattr(LaneGraphics, name, method)
    try:
        yield
    finally:
        for name, method in current.items():
            setattr(LaneGraphics, name, method)
