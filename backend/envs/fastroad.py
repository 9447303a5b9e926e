"""An exact fast path for highway-env's road update.

Stock ``Road`` spends most of a 15 Hz sub-step in two O(n^2) loops: every vehicle's IDM/MOBIL decision asks
``Road.neighbour_vehicles``, which projects *every* vehicle onto a lane (``Lane.local_coordinates``), and
``Road.step`` runs the collision check over all pairs. :class:`FastRoad` changes neither result:

* While the vehicles decide (``Road.act``) no position moves, so each lane's projections of all vehicles are
  computed once per sub-step, with the very same ``local_coordinates`` / ``on_lane`` calls, and kept sorted by
  (longitudinal coordinate, list position). A neighbour query is then a bisection plus a short scan that
  reproduces the stock loop's tie rules: the front vehicle is the *last* in list order among those at the
  smallest coordinate ``>= s``, the rear one the *first* among those at the largest coordinate ``< s``.
* A pair of vehicles can only collide (or be pushed apart) if it passes highway-env's spherical pre-check
  ``|p_j - p_i| <= (d_i + d_j) / 2 + v_i dt``; a vectorised, slightly conservative box test keeps every such pair
  and the stock ``handle_collisions`` is then called on the survivors in the stock (i, j) order, so impacts that
  later pairs overwrite are overwritten the same way.

* Lane coordinates are a pure function of a lane and a position, and highway-env asks for the same ones many
  times per sub-step (a vehicle's own lane coordinates in ``follow_road``, ``steering_control``,
  ``lane_distance_to``, the neighbour tables and the next sub-step's ``get_closest_lane_index``).
  :class:`CachedStraightLane` memoises ``local_coordinates`` keyed by the exact bytes of the position, and the
  road empties the memo at every sub-step, so a cached answer is always the one the stock code computes.

Anything the shortcuts do not cover (road objects, connected-lane neighbour search) takes the stock path.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Iterator
from contextlib import contextmanager
from math import isfinite
from typing import TYPE_CHECKING

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork

if TYPE_CHECKING:
    from highway_env.vehicle.kinematics import Vehicle

#: relative and absolute slack of the collision broad phase: covers the rounding of ``np.linalg.norm``
BROAD_PHASE_SLACK = (1e-6, 1e-6)

_FLOAT64 = np.dtype(np.float64)


class CachedStraightLane(StraightLane):
    """A ``StraightLane`` whose ``local_coordinates`` are memoised per exact position (see module docstring).

    On a lane along the x axis (``direction == (1.0, 0.0)``, as every lane of the highway is) the stock
    ``np.dot(position - start, direction)`` is ``dx * 1.0 + dy * 0.0``: the product by one is exact and adding
    a signed zero to a non-zero finite ``dx`` returns ``dx``, whatever order or fused multiply-add the dot
    product uses; likewise the lateral coordinate is ``dy``. Those are returned straight away; a zero or
    non-finite difference, or any other lane, goes through the stock computation.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.coordinates_cache: dict[bytes, tuple[float, float]] = {}
        self._along_x = bool(self.direction[0] == 1.0 and self.direction[1] == 0.0)
        self._start_xy = (float(self.start[0]), float(self.start[1]))

    @classmethod
    def from_lane(cls, lane: StraightLane) -> CachedStraightLane:
        """The same lane (built by the same constructor from the same arguments), with a memo."""
        return cls(
            lane.start,
            lane.end,
            width=lane.width,
            line_types=lane.line_types,
            forbidden=lane.forbidden,
            speed_limit=lane.speed_limit,
            priority=lane.priority,
        )

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        if type(position) is not np.ndarray or position.dtype is not _FLOAT64 or position.shape != (2,):
            return super().local_coordinates(position)
        key = position.tobytes()
        coordinates = self.coordinates_cache.get(key)
        if coordinates is None:
            coordinates = self.coordinates_cache[key] = self._coordinates(position)
        return coordinates

    def _coordinates(self, position: np.ndarray) -> tuple[float, float]:
        if self._along_x:
            x, y = position.tolist()
            dx, dy = x - self._start_xy[0], y - self._start_xy[1]
            if dx != 0.0 and dy != 0.0 and isfinite(dx) and isfinite(dy):
                return dx, dy
        return super().local_coordinates(position)

    def on_lane(
        self, position: np.ndarray, longitudinal: float | None = None, lateral: float | None = None, margin: float = 0
    ) -> bool:
        """Stock ``on_lane`` (same comparisons on the same values), without numpy on scalars."""
        if longitudinal is None or lateral is None:
            longitudinal, lateral = self.local_coordinates(position)
        return (
            abs(lateral) <= self.width / 2 + margin
            and -self.VEHICLE_LENGTH <= longitudinal < self.length + self.VEHICLE_LENGTH
        )


class FastRoadNetwork(RoadNetwork):
    """A ``RoadNetwork`` of memoising straight lanes whose closest-lane search skips repeated work.

    ``get_closest_lane_index`` runs for every vehicle after every sub-step. The stock version evaluates
    ``distance_with_heading`` lane by lane and takes ``np.argmin`` of the list; here the heading term is computed
    once per distinct lane heading (a straight lane's heading does not depend on the position along it) and
    the first minimum is found without building an array. Each lane's distance is the stock expression,
    operand for operand, so the chosen lane is the stock one.
    """

    @classmethod
    def from_network(cls, network: RoadNetwork) -> FastRoadNetwork:
        """The same graph, with every exact ``StraightLane`` replaced by its :class:`CachedStraightLane` twin."""
        fast = cls()
        for start, lanes_by_end in network.graph.items():
            for end, lanes in lanes_by_end.items():
                for lane in lanes:
                    twin = CachedStraightLane.from_lane(lane) if type(lane) is StraightLane else lane
                    fast.add_lane(start, end, twin)
        return fast

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        super().add_lane(_from, _to, lane)
        self._entries: list[tuple[AbstractLane, LaneIndex]] | None = None

    def _lane_entries(self) -> list[tuple[AbstractLane, LaneIndex]] | None:
        """(lane, index) in the stock iteration order, or None when a lane is not a memoising straight lane.

        Rebuilt whenever the lane count changes (``add_lane`` or a direct edit of ``graph``)."""
        count = sum(len(lanes) for lanes_by_end in self.graph.values() for lanes in lanes_by_end.values())
        entries = getattr(self, "_entries", None)
        if entries is None or len(entries) != count:
            entries = [
                (lane, (start, end, k))
                for start, lanes_by_end in self.graph.items()
                for end, lanes in lanes_by_end.items()
                for k, lane in enumerate(lanes)
            ]
            self._entries = entries
            self._all_cached = all(type(lane) is CachedStraightLane for lane, _ in entries)
        return entries if self._all_cached else None

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        entries = self._lane_entries()
        if heading is None or entries is None:
            return super().get_closest_lane_index(position, heading)
        angles: dict[float, float] = {}
        best_index, best_distance = None, None
        for lane, index in entries:
            s, r = lane.local_coordinates(position)
            angle = angles.get(lane.heading)
            if angle is None:
                angle = angles[lane.heading] = np.abs(lane.local_angle(heading, s))
            distance = abs(r) + max(s - lane.length, 0) + max(0 - s, 0) + 1.0 * angle
            if distance != distance:  # NaN: let the stock argmin decide
                return super().get_closest_lane_index(position, heading)
            if best_distance is None or distance < best_distance:
                best_index, best_distance = index, distance
        return best_index


class _LaneTable:
    """Vehicles on one lane, sorted by (longitudinal coordinate, position in the road's list)."""

    __slots__ = ("keys", "vehicles")

    def __init__(self, lane: AbstractLane, vehicles: list[Vehicle]) -> None:
        rows = []
        for order, vehicle in enumerate(vehicles):
            s_v, lat_v = lane.local_coordinates(vehicle.position)
            if lane.on_lane(vehicle.position, s_v, lat_v, margin=1):
                rows.append((s_v, order, vehicle))
        rows.sort(key=lambda row: (row[0], row[1]))
        self.keys = [row[0] for row in rows]
        self.vehicles = [row[2] for row in rows]

    def neighbours(self, vehicle: Vehicle, s: float) -> tuple[Vehicle | None, Vehicle | None]:
        """Front and rear vehicles of ``vehicle`` at coordinate ``s``, with the stock loop's tie rules."""
        keys, vehicles = self.keys, self.vehicles
        start = bisect_left(keys, s)
        front = None
        front_key = None
        for k in range(start, len(keys)):
            if front_key is not None and keys[k] != front_key:
                break
            if vehicles[k] is vehicle:
                continue
            front, front_key = vehicles[k], keys[k]
        rear = None
        rear_key = None
        for k in range(start - 1, -1, -1):
            if rear_key is not None and keys[k] != rear_key:
                break
            if vehicles[k] is vehicle:
                continue
            rear, rear_key = vehicles[k], keys[k]
        return front, rear


class FastRoad(Road):
    """A drop-in ``Road`` whose updates equal the stock ones bit for bit, several times faster.

    Installed by :class:`~backend.envs.highway.InterjectHighwayEnv` when ``fast=True``; the stock ``Road``
    stays the reference path (``fast=False``) and ``tests/envs/test_fastroad.py`` proves the two agree.
    """

    network: RoadNetwork

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._tables: dict[int, _LaneTable] | None = None
        if self.network is not None:
            self.network = FastRoadNetwork.from_network(self.network)

    def _shortcuts_apply(self) -> bool:
        return not self.objects and not self.neighbour_vehicles_connected_lanes

    def act(self) -> None:
        """Let every vehicle decide, with lane projections cached while positions are frozen."""
        if not self._shortcuts_apply():
            super().act()
            return
        with self.frozen_positions():
            for vehicle in self.vehicles:
                vehicle.act()

    @contextmanager
    def frozen_positions(self) -> Iterator[None]:
        """Answer neighbour queries from sorted lane tables; the caller promises that no position moves."""
        self._tables = {}
        try:
            yield
        finally:
            self._tables = None

    def neighbour_vehicles(
        self, vehicle: Vehicle, lane_index: LaneIndex = None
    ) -> tuple[Vehicle | None, Vehicle | None]:
        """Stock ``Road.neighbour_vehicles``, answered from the sorted lane tables inside :meth:`act`."""
        if self._tables is None:
            return super().neighbour_vehicles(vehicle, lane_index)
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        table = self._tables.get(id(lane))
        if table is None:
            table = self._tables[id(lane)] = _LaneTable(lane, self.vehicles)
        return table.neighbours(vehicle, s)

    def step(self, dt: float) -> None:
        """Stock dynamics, then collisions checked only on the pairs a broad phase cannot rule out."""
        self.clear_coordinate_caches()
        if not self._shortcuts_apply():
            super().step(dt)
            return
        vehicles = self.vehicles
        for vehicle in vehicles:
            vehicle.step(dt)
        for i, j in candidate_pairs(vehicles, dt):
            vehicles[i].handle_collisions(vehicles[j], dt)

    def clear_coordinate_caches(self) -> None:
        """Forget memoised lane coordinates (positions are about to move; bounds the memo's size)."""
        for lanes_by_end in self.network.graph.values():
            for lanes in lanes_by_end.values():
                for lane in lanes:
                    if isinstance(lane, CachedStraightLane):
                        lane.coordinates_cache.clear()


def candidate_pairs(vehicles: list[Vehicle], dt: float) -> list[tuple[int, int]]:
    """Pairs (i < j), in lexicographic order, that may pass highway-env's spherical collision pre-check.

    Every pair with ``|p_j - p_i| <= (d_i + d_j) / 2 + v_i dt`` is kept (both coordinate gaps are at most the
    distance); a few more may be, and the exact check that follows discards them.
    """
    n = len(vehicles)
    if n < 2:
        return []
    positions = np.array([v.position for v in vehicles], dtype=np.float64)
    diagonals = np.array([v.diagonal for v in vehicles], dtype=np.float64)
    reach = np.maximum(np.array([v.speed for v in vehicles], dtype=np.float64), 0.0) * dt
    radius = (diagonals[:, None] + diagonals[None, :]) / 2 + reach[:, None]
    relative, absolute = BROAD_PHASE_SLACK
    bound = radius * (1 + relative) + absolute
    gap_x = np.abs(positions[None, :, 0] - positions[:, None, 0])
    gap_y = np.abs(positions[None, :, 1] - positions[:, None, 1])
    close = (gap_x <= bound) & (gap_y <= bound)
    rows, cols = np.nonzero(np.triu(close, k=1))
    return list(zip(rows.tolist(), cols.tolist(), strict=True))
