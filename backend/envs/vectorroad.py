"""An exact vectorised road: every IDM vehicle of a sub-step decided and moved together, over numpy arrays.

:class:`~backend.envs.fastroad.FastRoad` keeps highway-env's per-vehicle Python (IDM, MOBIL, the steering and
speed controller, the kinematic bicycle) and removes only its O(n^2) searches; with ~51 vehicles that Python is
nearly all of a policy step. :class:`VectorRoad` computes the same numbers for all ``IDMVehicle`` s of a
sub-step at once and writes them back into the vehicles, so everything that reads a vehicle (observations,
rewards, drawing, snapshots) sees what stock highway-env would have left there.

How one sub-step is reproduced (``Road.act`` then ``Road.step``):

* **Neighbours.** Positions do not move while vehicles decide, so each lane's members (``on_lane`` with a
  1 m margin) are sorted once by (longitudinal coordinate, list position); the front vehicle of a query is the
  *last* in list order of the first run of equal coordinates ``>= s`` (skipping the querying vehicle itself),
  the rear one the *first* of the last run ``< s``: the tie rules of the stock loop.
* **Order.** A vehicle's decision reads other vehicles' positions, speeds, headings, lanes and target speeds,
  which no decision changes, and, in one place, their *target lanes*: a vehicle in the middle of a lane change
  aborts it if a vehicle already heading for the same lane is within its desired gap, and targets of vehicles
  earlier in the list are the ones they chose this sub-step. Everything is computed vectorised; then one short
  Python pass over the vehicles, in list order, applies the lane decisions (MOBIL's choice, or the abort
  against the live targets), so the order dependence is the stock one.
* **Arithmetic.** Each expression is the stock expression operand for operand (the same association, Python's
  ``max``/``min`` tie rules as ``np.where`` on the same comparison, ``np.clip`` of a scalar as
  :func:`~backend.envs.scalarclip.scalar_clip`'s two comparisons, ``np.power(x, 2)`` as ``x * x`` as numpy does
  it, the deciding vehicle's own ``DELTA`` in every IDM term it evaluates, as stock does). Basic IEEE
  operations on arrays round exactly as on scalars. The transcendental functions and the 2-vector dot product
  go through :mod:`backend.envs.exactmath`, which uses the array call only where, on this CPU, it equals the
  scalar call numpy makes in stock highway-env, and otherwise ``math`` or numpy per element.
* **Lane coordinates.** On a lane along the x axis stock ``np.dot(position - start, direction)`` is
  ``dx * 1.0 + dy * 0.0``: both products are exact, so whatever order or fusing the dot uses, the result is
  ``dx`` unless every term is a zero (likewise the lateral coordinate is ``dy`` unless ``dy`` is ``-0.0``). Those
  rare elements (and non-finite ones) are computed by the stock ``local_coordinates``.
* **Random draws.** A sub-step of IDM vehicles draws no random number unless a vehicle reaches the end of its
  lane (``follow_road``); then, as for anything else the vector path does not cover (other vehicle classes,
  routes, several roads, recorded histories, road objects), the whole sub-step takes the scalar path of
  :class:`FastRoad`, so the draws happen in the stock order.

Not vectorised, on purpose: the ego vehicle (``MDPVehicle``/``ControlledVehicle``, whose ``act`` reads only
itself) acts and steps through its own stock methods, and collisions are the stock ``handle_collisions`` on the
pairs that a broad phase keeps (only pairs with a vehicle that checks collisions can do anything).
``tests/envs/test_vectorroad.py`` compares every vehicle after every sub-step with stock highway-env.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle

from backend.envs import exactmath
from backend.envs.fastroad import CachedStraightLane, FastRoad, candidate_pairs

if TYPE_CHECKING:
    from highway_env.road.road import LaneIndex, RoadNetwork
    from highway_env.vehicle.kinematics import Vehicle

#: vehicle classes whose ``act`` reads only the vehicle itself: they act and step on their own stock methods
SELF_CONTAINED = (MDPVehicle, ControlledVehicle)

#: IDMVehicle class attributes the vector path reads from the class; an instance that overrides one goes scalar
_CLASS_CONSTANTS = frozenset(
    {
        "ACC_MAX",
        "COMFORT_ACC_MAX",
        "COMFORT_ACC_MIN",
        "DISTANCE_WANTED",
        "TIME_WANTED",
        "POLITENESS",
        "LANE_CHANGE_MIN_ACC_GAIN",
        "LANE_CHANGE_MAX_BRAKING_IMPOSED",
        "LANE_CHANGE_DELAY",
        "TAU_PURSUIT",
        "KP_LATERAL",
        "KP_HEADING",
        "MAX_STEERING_ANGLE",
        "LENGTH",
        "MAX_SPEED",
        "MIN_SPEED",
    }
)

Array = np.ndarray


@dataclass(frozen=True)
class StraightRoad:
    """One road of parallel lanes along the x axis: what the vector path needs to know about the network."""

    lanes: tuple[CachedStraightLane, ...]
    indices: tuple[LaneIndex, ...]
    lane_of: dict[LaneIndex, int]
    x0: Array  # (K,) lane start x [m]
    y0: Array  # (K,) lane start y [m]
    length: float  # [m], every lane
    width: float  # [m], every lane
    heading: float  # [rad], every lane (0.0)
    speed_limit: float  # [m/s], every lane
    vehicle_length: float  # the lanes' VEHICLE_LENGTH [m]

    @classmethod
    def of(cls, network: RoadNetwork) -> StraightRoad | None:
        """The road, or None when the network is anything else (several roads, other lanes, unequal lanes)."""
        if len(network.graph) != 1:
            return None
        ((start, lanes_by_end),) = network.graph.items()
        if len(lanes_by_end) != 1:
            return None
        ((end, lanes),) = lanes_by_end.items()
        if not lanes or any(type(lane) is not CachedStraightLane or not lane._along_x for lane in lanes):
            return None
        first = lanes[0]
        same = all(
            lane.length == first.length
            and lane.width == first.width
            and lane.heading == first.heading
            and lane.speed_limit == first.speed_limit
            and lane.VEHICLE_LENGTH == first.VEHICLE_LENGTH
            and not lane.forbidden
            for lane in lanes
        )
        if not same or first.speed_limit is None:
            return None
        indices = tuple((start, end, k) for k in range(len(lanes)))
        return cls(
            lanes=tuple(lanes),
            indices=indices,
            lane_of={index: k for k, index in enumerate(indices)},
            x0=np.array([lane.start[0] for lane in lanes], dtype=np.float64),
            y0=np.array([lane.start[1] for lane in lanes], dtype=np.float64),
            length=first.length,
            width=first.width,
            heading=first.heading,
            speed_limit=first.speed_limit,
            vehicle_length=first.VEHICLE_LENGTH,
        )

    def coordinates(self, x: Array, y: Array) -> tuple[Array, Array]:
        """Stock ``local_coordinates`` of every (x[i], y[i]) on every lane: (s, r), each (n, K)."""
        s = x[:, None] - self.x0[None, :]
        r = y[:, None] - self.y0[None, :]
        odd = (s == 0.0) | ((r == 0.0) & np.signbit(r)) | ~np.isfinite(s) | ~np.isfinite(r)
        if odd.any():
            for i, k in zip(*np.nonzero(odd), strict=True):
                s[i, k], r[i, k] = self.lanes[k].local_coordinates(np.array([x[i], y[i]]))
        return s, r


class VectorRoad(FastRoad):
    """A drop-in ``Road`` whose sub-steps equal stock highway-env's bit for bit, computed over arrays.

    Installed by :class:`~backend.envs.highway.InterjectHighwayEnv` when ``fast=True``; whatever the vector path
    does not cover falls back to :class:`~backend.envs.fastroad.FastRoad` (module docstring).
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._layout: tuple[RoadNetwork, StraightRoad | None] | None = None
        self._vetted: dict[int, Vehicle] = {}

    # -- applicability ------------------------------------------------------------------------------------

    def straight_road(self) -> StraightRoad | None:
        """The network as a :class:`StraightRoad` (memoised per network object), or None."""
        if self._layout is None or self._layout[0] is not self.network:
            self._layout = (self.network, StraightRoad.of(self.network))
        return self._layout[1]

    def _split(self) -> tuple[list[int], list[int]] | None:
        """(rows of IDM vehicles, rows of self-contained vehicles), or None when the vector path does not apply."""
        if not self._shortcuts_apply() or self.record_history:
            return None
        idm, other = [], []
        vetted = self._vetted
        for row, vehicle in enumerate(self.vehicles):
            kind = type(vehicle)
            if kind is IDMVehicle:
                if vetted.get(id(vehicle)) is not vehicle:
                    if not _CLASS_CONSTANTS.isdisjoint(vars(vehicle)):
                        return None
                    vetted[id(vehicle)] = vehicle
                if vehicle.route:
                    return None
                idm.append(row)
            elif kind in SELF_CONTAINED:
                other.append(row)
            else:
                return None
        return idm, other

    # -- Road.act -------------------------------------------------------------------------------------------

    def act(self) -> None:
        """Every vehicle's decision, the IDM vehicles' all at once (module docstring)."""
        split = self._split()
        road = self.straight_road() if split is not None else None
        if split is None or road is None or not split[0]:
            super().act()
            return
        idm_rows, other_rows = split
        traffic = _Traffic.gather(self.vehicles, road)
        if traffic is None or _reaches_lane_end(traffic, idm_rows, road):
            super().act()
            return
        vehicles = self.vehicles
        for row in other_rows:
            vehicles[row].act()
        _Decisions(traffic, road, np.array(idm_rows, dtype=np.intp), vehicles).apply()

    # -- Road.step ------------------------------------------------------------------------------------------

    def step(self, dt: float) -> None:
        """Stock dynamics for every vehicle (the IDM vehicles' over arrays), then the stock collision checks."""
        split = self._split()
        road = self.straight_road() if split is not None else None
        if split is None or road is None or not split[0]:
            super().step(dt)
            return
        self.clear_coordinate_caches()
        idm_rows, other_rows = split
        vehicles = self.vehicles
        for row in other_rows:
            vehicles[row].step(dt)
        _step_idm([vehicles[row] for row in idm_rows], road, dt)
        for i, j in checked_pairs(vehicles, dt):
            vehicles[i].handle_collisions(vehicles[j], dt)


# -- state ------------------------------------------------------------------------------------------------------


@dataclass
class _Traffic:
    """Every vehicle's state as arrays, row = position in the road's list."""

    x: Array
    y: Array
    heading: Array
    speed: Array
    lane: Array  # lane number k
    target: Array  # target lane number k
    target_speed: Array
    delta: Array
    timer: Array
    crashed: Array
    lane_change: Array  # enable_lane_change
    s: Array  # (n, K) longitudinal coordinate on every lane
    r: Array  # (n, K) lateral coordinate on every lane
    cos: Array
    sin: Array

    @classmethod
    def gather(cls, vehicles: list[Vehicle], road: StraightRoad) -> _Traffic | None:
        lane_of = road.lane_of
        try:
            lane = np.array([lane_of[v.lane_index] for v in vehicles], dtype=np.intp)
            target = np.array([lane_of[v.target_lane_index] for v in vehicles], dtype=np.intp)
        except (KeyError, TypeError, AttributeError):
            return None
        if any(v.lane is not road.lanes[k] for v, k in zip(vehicles, lane.tolist(), strict=True)):
            return None
        position = np.array([v.position for v in vehicles], dtype=np.float64)
        if position.shape != (len(vehicles), 2) or not np.isfinite(position).all():
            return None
        x, y = position[:, 0].copy(), position[:, 1].copy()
        heading = np.array([v.heading for v in vehicles], dtype=np.float64)
        speed = np.array([v.speed for v in vehicles], dtype=np.float64)
        s, r = road.coordinates(x, y)
        return cls(
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            lane=lane,
            target=target,
            target_speed=np.array([getattr(v, "target_speed", 0) for v in vehicles], dtype=np.float64),
            delta=np.array([getattr(v, "DELTA", IDMVehicle.DELTA) for v in vehicles], dtype=np.float64),
            timer=np.array([getattr(v, "timer", 0.0) for v in vehicles], dtype=np.float64),
            crashed=np.array([v.crashed for v in vehicles], dtype=bool),
            lane_change=np.array([getattr(v, "enable_lane_change", False) for v in vehicles], dtype=bool),
            s=s,
            r=r,
            cos=exactmath.cos(heading),
            sin=exactmath.sin(heading),
        )


def _reaches_lane_end(traffic: _Traffic, rows: list[int], road: StraightRoad) -> bool:
    """Whether an IDM vehicle that acts is past its target lane's end (``follow_road`` may draw a lane)."""
    rows_array = np.array(rows, dtype=np.intp)
    active = rows_array[~traffic.crashed[rows_array]]
    s_target = traffic.s[active, traffic.target[active]]
    return bool(np.any(s_target > road.length - road.vehicle_length / 2))


# -- vector forms of stock helpers --------------------------------------------------------------------------


def _clip(x: Array, low: float, high: float) -> Array:
    """``np.clip`` of each scalar, with its tie and NaN rules (see :func:`backend.envs.scalarclip.scalar_clip`)."""
    low_bounded = np.where(low > x, low, x)
    return np.where(high < low_bounded, high, low_bounded)


def _not_zero(x: Array, eps: float = 1e-2) -> Array:
    """``highway_env.utils.not_zero`` of each element."""
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def _wrap_to_pi(x: Array) -> Array:
    """``highway_env.utils.wrap_to_pi`` of each element."""
    shifted = x + np.pi
    return exactmath.remainder(shifted, np.full(shifted.shape, 2 * np.pi)) - np.pi


def _dot_heading(a0: Array, a1: Array, cos: Array, sin: Array) -> Array:
    """``np.dot([a0, a1], [cos, sin])`` per element."""
    return exactmath.dot2(np.stack((a0, a1), axis=1), np.stack((cos, sin), axis=1))


# -- Road.act for the IDM vehicles ----------------------------------------------------------------------------


class _Decisions:
    """One sub-step's IDM/MOBIL decisions and controller commands for the IDM vehicles (``IDMVehicle.act``)."""

    def __init__(self, traffic: _Traffic, road: StraightRoad, idm_rows: Array, vehicles: list[Vehicle]) -> None:
        self.t = traffic
        self.road = road
        self.vehicles = vehicles
        self.rows = idm_rows[~traffic.crashed[idm_rows]]  # crashed IDM vehicles do not act
        self.n = len(vehicles)
        self.members = (np.abs(traffic.r) <= road.width / 2 + 1) & (
            (-road.vehicle_length <= traffic.s) & (traffic.s < road.length + road.vehicle_length)
        )
        self.front, self.rear = _neighbours(traffic.s, self.members)
        velocity_x = traffic.speed * traffic.cos
        velocity_y = traffic.speed * traffic.sin
        self.vx, self.vy = velocity_x, velocity_y

    # the stock formulas, over arrays of (ego, front) pairs ------------------------------------------------

    def desired_gap(self, ego: Array, front: Array) -> Array:
        """``IDMVehicle.desired_gap(ego, front)`` per pair (projected)."""
        t = self.t
        dv = _dot_heading(self.vx[ego] - self.vx[front], self.vy[ego] - self.vy[front], t.cos[ego], t.sin[ego])
        ab = -IDMVehicle.COMFORT_ACC_MAX * IDMVehicle.COMFORT_ACC_MIN
        speed = t.speed[ego]
        return IDMVehicle.DISTANCE_WANTED + speed * IDMVehicle.TIME_WANTED + speed * dv / (2 * np.sqrt(ab))

    def acceleration(self, ego: Array, front: Array, delta: Array) -> Array:
        """``IDMVehicle.acceleration(ego, front)`` per pair, with the deciding vehicle's ``DELTA``; -1: no vehicle."""
        t = self.t
        has_ego, has_front = ego >= 0, front >= 0
        e = np.where(has_ego, ego, 0)
        f = np.where(has_front, front, 0)
        target_speed = _clip(t.target_speed[e], 0, self.road.speed_limit)
        speed = t.speed[e]
        ratio = np.where(speed < 0, 0.0, speed) / np.abs(_not_zero(target_speed))
        acceleration = IDMVehicle.COMFORT_ACC_MAX * (1 - exactmath.power(ratio, delta))
        lane = t.lane[e]
        distance = t.s[f, lane] - t.s[e, lane]
        quotient = self.desired_gap(e, f) / _not_zero(distance)
        with_front = acceleration - IDMVehicle.COMFORT_ACC_MAX * (quotient * quotient)
        return np.where(has_ego, np.where(has_front, with_front, acceleration), 0.0)

    # decisions -----------------------------------------------------------------------------------------------

    def apply(self) -> None:
        t, rows = self.t, self.rows
        lane, target = t.lane, t.target.copy()
        changers = rows[t.lane_change[rows]]
        ongoing = changers[lane[changers] != target[changers]]
        deciders = changers[(lane[changers] == target[changers]) & (t.timer[changers] > IDMVehicle.LANE_CHANGE_DELAY)]
        choice = self.mobil_choices(deciders)
        blockers = self.abort_candidates(ongoing)

        live = target.tolist()
        lanes = lane.tolist()
        vehicles, indices = self.vehicles, self.road.indices
        choice_of = dict(zip(deciders.tolist(), choice.tolist(), strict=True))
        for row in changers.tolist():
            if lanes[row] != live[row]:
                goal = live[row]
                if any(live[v] == goal for v in blockers.get(row, ())):
                    live[row] = lanes[row]
                    vehicles[row].target_lane_index = vehicles[row].lane_index
            elif row in choice_of:
                vehicles[row].timer = 0
                chosen = choice_of[row]
                if chosen >= 0:
                    live[row] = chosen
                    vehicles[row].target_lane_index = indices[chosen]
        target = np.array(live, dtype=np.intp)
        steering = self.steering(rows, target[rows])
        acceleration = self.idm(rows, target[rows])
        for row, steer, accelerate in zip(rows.tolist(), steering, acceleration, strict=True):
            vehicles[row].action = {"steering": steer, "acceleration": accelerate}

    def abort_candidates(self, ongoing: Array) -> dict[int, list[int]]:
        """For each vehicle changing lane: the vehicles within its desired gap that would make it abort, were
        they heading for its target lane (``change_lane_policy``; the target test is done in list order)."""
        if ongoing.size == 0:
            return {}
        t, n = self.t, self.n
        ego = np.repeat(ongoing, n)
        other = np.tile(np.arange(n), ongoing.size)
        lane = t.lane[ego]
        distance = t.s[other, lane] - t.s[ego, lane]
        gap = self.desired_gap(ego, other)
        close = ((other != ego) & (t.lane[other] != t.target[ego]) & (distance > 0) & (distance < gap)).reshape(
            ongoing.size, n
        )
        # every vehicle on this road is a ControlledVehicle (IDMVehicle or SELF_CONTAINED)
        return {row: np.flatnonzero(hits).tolist() for row, hits in zip(ongoing.tolist(), close, strict=True)}

    def mobil_choices(self, deciders: Array) -> Array:
        """The lane each decider's MOBIL picks (the last acceptable side lane, left then right), -1 for none."""
        choice = np.full(deciders.size, -1, dtype=np.intp)
        if deciders.size == 0:
            return choice
        t, road = self.t, self.road
        k_max = len(road.lanes) - 1
        for offset in (-1, 1):  # RoadNetwork.side_lanes order: left, then right
            side = t.lane[deciders] + offset
            exists = (side >= 0) & (side <= k_max)
            ego = deciders[exists]
            if ego.size == 0:
                continue
            lane = side[exists]
            s, r = t.s[ego, lane], t.r[ego, lane]
            reachable = (np.abs(r) <= 2 * road.width) & ((s >= 0) & (s < road.length + road.vehicle_length))
            moving = ~(np.abs(t.speed[ego]) < 1)
            new_preceding, new_following = self.front[ego, lane], self.rear[ego, lane]
            own = t.lane[ego]
            old_preceding, old_following = self.front[ego, own], self.rear[ego, own]
            delta = t.delta[ego]
            pairs = (
                (new_following, new_preceding),
                (new_following, ego),
                (ego, new_preceding),
                (ego, old_preceding),
                (old_following, ego),
                (old_following, old_preceding),
            )
            m = ego.size
            a = self.acceleration(
                np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]), np.tile(delta, 6)
            ).reshape(6, m)
            new_following_a, new_following_pred_a, self_pred_a, self_a, old_following_a, old_following_pred_a = a
            jerk = (
                self_pred_a
                - self_a
                + IDMVehicle.POLITENESS
                * (new_following_pred_a - new_following_a + old_following_pred_a - old_following_a)
            )
            safe = ~(new_following_pred_a < -IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED)
            gain = ~(jerk < IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN)
            accept = reachable & moving & safe & gain
            slot = np.flatnonzero(exists)[accept]
            choice[slot] = lane[accept]
        return choice

    # commands ----------------------------------------------------------------------------------------------

    def steering(self, rows: Array, target: Array) -> list:
        """``ControlledVehicle.steering_control(target lane)``, then ``IDMVehicle.act``'s clip, per vehicle."""
        t = self.t
        s, r = t.s[rows, target], t.r[rows, target]
        speed, heading = t.speed[rows], t.heading[rows]
        del s  # the lane heading of a straight lane does not depend on the coordinate ahead
        lane_future_heading = self.road.heading
        lateral_speed_command = -IDMVehicle.KP_LATERAL * r
        heading_command = exactmath.arcsin(_clip(lateral_speed_command / _not_zero(speed), -1, 1))
        heading_ref = lane_future_heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = IDMVehicle.KP_HEADING * _wrap_to_pi(heading_ref - heading)
        slip_angle = exactmath.arcsin(_clip(IDMVehicle.LENGTH / 2 / _not_zero(speed) * heading_rate_command, -1, 1))
        steering_angle = exactmath.arctan(2 * exactmath.tan(slip_angle))
        limit = IDMVehicle.MAX_STEERING_ANGLE
        steering_angle = _clip(_clip(steering_angle, -limit, limit), -limit, limit)
        return list(steering_angle)

    def idm(self, rows: Array, target: Array) -> list:
        """``IDMVehicle.act``'s longitudinal command: IDM behind the front vehicle of the current lane and, during
        a lane change, of the target lane too (the smaller), clipped."""
        t = self.t
        own = t.lane[rows]
        changing = own != target
        delta = t.delta[rows]
        both = self.acceleration(
            np.concatenate([rows, rows]),
            np.concatenate([self.front[rows, own], self.front[rows, target]]),
            np.concatenate([delta, delta]),
        )
        current, on_target = both[: rows.size], both[rows.size :]
        acceleration = np.where(changing & (on_target < current), on_target, current)
        return list(_clip(acceleration, -IDMVehicle.ACC_MAX, IDMVehicle.ACC_MAX))


def _neighbours(s: Array, members: Array) -> tuple[Array, Array]:
    """Front and rear vehicle (row, -1 for none) of every vehicle on every lane, with the stock tie rules.

    ``s[i, k]`` is vehicle i's coordinate on lane k, which is both its query coordinate and, when it is a
    member of lane k, its key there; so a query meets the querying vehicle only in the run of keys equal to
    its own coordinate, never among the smaller ones.
    """
    n, lanes = s.shape
    front = np.full((n, lanes), -1, dtype=np.intp)
    rear = np.full((n, lanes), -1, dtype=np.intp)
    rows = np.arange(n)
    for k in range(lanes):
        on_lane = np.flatnonzero(members[:, k])
        m = on_lane.size
        if m == 0:
            continue
        keys = s[on_lane, k]
        order = np.argsort(keys, kind="stable")  # stable: equal keys stay in list order
        sorted_keys, who = keys[order], on_lane[order]
        starts_run = np.empty(m, dtype=bool)
        starts_run[0] = True
        np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=starts_run[1:])
        run_starts = np.flatnonzero(starts_run)
        run_ends = np.append(run_starts[1:] - 1, m - 1)
        run = np.cumsum(starts_run) - 1
        run_first, run_last = run_starts[run], run_ends[run]

        query = s[:, k]
        at = np.searchsorted(sorted_keys, query, side="left")  # first key >= query: the start of a run
        has_rear = at > 0
        rear[has_rear, k] = who[run_first[at[has_rear] - 1]]

        has_front = at < m
        last = run_last[np.minimum(at, m - 1)]
        candidate = np.where(has_front, who[last], -1)
        itself = has_front & (candidate == rows)
        if itself.any():
            same_run = itself & (last > at)  # another vehicle shares the run: the one before, in list order
            candidate[same_run] = who[last[same_run] - 1]
            alone = itself & ~same_run
            following = last[alone] + 1
            beyond = following < m
            replacement = np.full(following.size, -1, dtype=np.intp)
            replacement[beyond] = who[run_last[following[beyond]]]
            candidate[alone] = replacement
        front[:, k] = candidate
    return front, rear


# -- Road.step for the IDM vehicles -----------------------------------------------------------------------------


def _step_idm(vehicles: list[Vehicle], road: StraightRoad, dt: float) -> None:
    """``IDMVehicle.step(dt)`` of every vehicle: clip the command, bicycle model, closest lane (stock order)."""
    speed = np.array([v.speed for v in vehicles], dtype=np.float64)
    heading = np.array([v.heading for v in vehicles], dtype=np.float64)
    crashed = np.array([v.crashed for v in vehicles], dtype=bool)
    steering = np.array([v.action["steering"] for v in vehicles], dtype=np.float64)
    command = np.array([v.action["acceleration"] for v in vehicles], dtype=np.float64)
    # Vehicle.clip_actions
    steering = np.where(crashed, 0.0, steering)
    command = np.where(crashed, -1.0 * speed, command)
    too_fast = speed > IDMVehicle.MAX_SPEED
    too_slow = ~too_fast & (speed < IDMVehicle.MIN_SPEED)
    bound_fast = 1.0 * (IDMVehicle.MAX_SPEED - speed)
    bound_slow = 1.0 * (IDMVehicle.MIN_SPEED - speed)
    command = np.where(too_fast & (bound_fast < command), bound_fast, command)
    command = np.where(too_slow & (bound_slow > command), bound_slow, command)
    # Vehicle.step
    beta = exactmath.arctan(1 / 2 * exactmath.tan(steering))
    course = heading + beta
    dx = speed * exactmath.cos(course) * dt
    dy = speed * exactmath.sin(course) * dt
    turn = speed * exactmath.sin(beta) / (IDMVehicle.LENGTH / 2) * dt
    gain = command * dt
    for v, steer, accelerate, step_x, step_y, rotation, speed_gain in zip(
        vehicles, steering.tolist(), command.tolist(), dx.tolist(), dy.tolist(), list(turn), gain.tolist(), strict=True
    ):
        v.timer += dt
        v.action["steering"] = steer
        v.action["acceleration"] = accelerate
        position = v.position
        position[0] += step_x
        position[1] += step_y
        if v.impact is not None:
            position += v.impact
            v.crashed = True
            v.impact = None
        v.heading += rotation
        v.speed += speed_gain
    _closest_lanes(vehicles, road)


def _closest_lanes(vehicles: list[Vehicle], road: StraightRoad) -> None:
    """``Vehicle.on_state_update``: each vehicle's lane is the closest in position and heading (first minimum)."""
    position = np.array([v.position for v in vehicles], dtype=np.float64)
    heading = np.array([v.heading for v in vehicles], dtype=np.float64)
    s, r = road.coordinates(position[:, 0].copy(), position[:, 1].copy())
    angle = np.abs(_wrap_to_pi(heading - road.heading))
    beyond = s - road.length
    before = 0.0 - s
    distance = np.abs(r) + np.where(beyond < 0, 0.0, beyond) + np.where(before < 0, 0.0, before) + 1.0 * angle[:, None]
    if np.isnan(distance).any():
        for v in vehicles:
            v.on_state_update()
        return
    closest = np.argmin(distance, axis=1).tolist()
    indices, lanes = road.indices, road.lanes
    for v, k in zip(vehicles, closest, strict=True):
        v.lane_index = indices[k]
        v.lane = lanes[k]


def checked_pairs(vehicles: list[Vehicle], dt: float) -> list[tuple[int, int]]:
    """:func:`~backend.envs.fastroad.candidate_pairs` less the pairs where neither vehicle checks collisions
    (``handle_collisions`` returns at once on those)."""
    checks = [v.check_collisions for v in vehicles]
    if not any(checks):
        return []
    return [(i, j) for i, j in candidate_pairs(vehicles, dt) if checks[i] or checks[j]]
