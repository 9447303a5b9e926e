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
* **Hand-over.** ``act`` gathers the state and writes the commands; ``step`` of the same sub-step takes both
  from ``act`` as arrays (:class:`_Commands`) instead of reading them back, since nothing moves a vehicle in
  between; the collision checks take the stepped positions, headings and speeds from the same arrays.
* **Carried state.** Every ``step`` writes every vehicle back, so whatever reads a vehicle after a sub-step
  (observation, reward, frames, recorded traffic, snapshots, previews and their roll-backs) sees what stock
  leaves there, with nothing to flush. What is *not* repeated is the reading: inside
  :meth:`VectorRoad.carried_state`, which :class:`~backend.envs.highway.InterjectHighwayEnv` holds around
  its ``_simulate`` (the sub-steps of one policy step), the next ``act`` takes the IDM vehicles' state from the
  arrays the last ``step`` wrote (:class:`_Carry`: positions, headings, speeds, lanes, the targets and timers
  ``act`` set, crash flags, updated after ``handle_collisions``, the only writer after the write-back) and
  reads only the self-contained vehicles (the ego car, which its action changes) afresh. The invariant the
  env guarantees: between two sub-steps of ``_simulate`` nothing but the road and the ego car's action writes
  a vehicle (highway-env's loop only renders there, and this env's ``_automatic_rendering`` only reads). The
  carried state is dropped on leaving the context, on any sub-step off the vector path and for any other
  vehicle list, and a copy of the road (snapshot, pickle) carries nothing, so the first sub-step of every
  policy step, and every sub-step of a caller that drives the road itself, reads the vehicles. In the same
  context ``act`` leaves the acting vehicles' new action dicts to the ``step`` that always follows it there
  (which writes each a new dict holding the clipped command, as stock's ``act`` makes one and its ``step``
  clips it in place); a caller outside the context gets them from ``act`` itself.
* **Random draws.** A sub-step of IDM vehicles draws no random number unless a vehicle reaches the end of its
  lane (``follow_road``); then, as for anything else the vector path does not cover (other vehicle classes,
  routes, several roads, recorded histories, road objects), the whole sub-step takes the scalar path of
  :class:`FastRoad`, so the draws happen in the stock order.

Not vectorised, on purpose: the ego vehicle (``MDPVehicle``/``ControlledVehicle``, whose ``act`` reads only
itself) acts through its own stock method, and collisions are the stock ``handle_collisions`` on the pairs that
a broad phase keeps (only pairs with a vehicle that checks collisions can do anything). The ego car's *step*
is ``Vehicle.step`` (``IDMVehicle.step`` less the timer), so where its class keeps that method,
``clip_actions``, ``on_state_update`` and IDMVehicle's ``MAX_SPEED``, ``MIN_SPEED`` and ``LENGTH``, the array
step moves it with the traffic, taking its command from the action dict its ``act`` wrote (:class:`_Moving`).
``tests/envs/test_vectorroad.py`` compares every vehicle after every sub-step with stock highway-env.

Cost (docs/driving.md, "The vectorised road"): the carried state, the leaner numpy calls and the ego car's
array step made a policy step 1.27x faster than before them in an interleaved A/B (20.0 against 25.3 ms of CPU,
4.2x the scalar fast road in the same loop; 3.5x in ``make bench BENCH=road`` before the ego car's step), on a
2-core AMD EPYC under a load average of about 3.3.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from backend.envs import exactmath
from backend.envs.fastroad import BROAD_PHASE_SLACK, CachedStraightLane, FastRoad

if TYPE_CHECKING:
    from highway_env.road.road import LaneIndex, RoadNetwork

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

#: the model constants of ``Vehicle.step`` (with ``clip_actions``), read from IDMVehicle by the array step
_STEP_CONSTANTS = ("MAX_SPEED", "MIN_SPEED", "LENGTH")

Array = np.ndarray


def _steps_like_idm(vehicle: Vehicle) -> bool:
    """Whether ``vehicle.step`` is ``Vehicle.step`` (``clip_actions``, the bicycle model, ``on_state_update``)
    with IDMVehicle's constants: then the array step moves it too (``IDMVehicle.step`` is that plus the timer)."""
    kind = type(vehicle)
    return (
        kind.step is Vehicle.step
        and kind.clip_actions is Vehicle.clip_actions
        and kind.on_state_update is Vehicle.on_state_update
        and all(getattr(kind, name) == getattr(IDMVehicle, name) for name in _STEP_CONSTANTS)
        and set(_STEP_CONSTANTS).isdisjoint(vars(vehicle))
    )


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
        if np.count_nonzero(odd):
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
        self._split_memo: tuple[tuple[int, ...], tuple[list[int], list[int]] | None] | None = None
        self._split_vehicles: tuple[Vehicle, ...] = ()
        self._split_arrays: tuple[Array, Array] = (np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp))
        self._split_moving: _Moving | None = None
        self._commands: _Commands | None = None
        self._carrying = False
        self._carry: _Carry | None = None

    def __getstate__(self) -> dict:
        """A copy (snapshot, pickle) starts outside any :meth:`carried_state` and with nothing handed over."""
        state = dict(self.__dict__)
        state.update(_commands=None, _carrying=False, _carry=None)
        return state

    @contextmanager
    def carried_state(self) -> Iterator[None]:
        """Inside, the IDM vehicles' state is carried as arrays from each ``step`` to the next ``act``.

        The caller promises that between this road's sub-steps nothing but the road itself writes an IDM
        vehicle (the env's ``_simulate``: the ego car's action and readers only); every vehicle is still written
        back at the end of every ``step``, so readers never depend on it (module docstring)."""
        outer = self._carrying, self._carry
        self._carrying, self._carry = True, None
        try:
            yield
        finally:
            self._carrying, self._carry = outer[0], None

    # -- applicability ------------------------------------------------------------------------------------

    def straight_road(self) -> StraightRoad | None:
        """The network as a :class:`StraightRoad` (memoised per network object), or None."""
        if self._layout is None or self._layout[0] is not self.network:
            self._layout = (self.network, StraightRoad.of(self.network))
        return self._layout[1]

    def _split(self) -> tuple[list[int], list[int]] | None:
        """(rows of IDM vehicles, rows of self-contained vehicles), or None when the vector path does not apply.

        Memoised per sequence of vehicle objects, which the memo keeps alive so that their ids stay theirs (a
        vehicle's class does not change; instance constants are read the first time the road sees the list)."""
        if not self._shortcuts_apply() or self.record_history:
            return None
        key = tuple(map(id, self.vehicles))
        if self._split_memo is not None and self._split_memo[0] == key:
            return self._split_memo[1]
        idm: list[int] = []
        other: list[int] = []
        split: tuple[list[int], list[int]] | None = (idm, other)
        for row, vehicle in enumerate(self.vehicles):
            kind = type(vehicle)
            if kind is IDMVehicle and _CLASS_CONSTANTS.isdisjoint(vars(vehicle)):
                idm.append(row)
            elif kind in SELF_CONTAINED:
                other.append(row)
            else:
                split = None
                break
        self._split_memo = (key, split)
        self._split_vehicles = tuple(self.vehicles)
        self._split_arrays = (np.array(idm, dtype=np.intp), np.array(other, dtype=np.intp))
        self._split_moving = None if split is None else _Moving.of(self.vehicles, idm, other)
        return split

    # -- Road.act -------------------------------------------------------------------------------------------

    def act(self) -> None:
        """Every vehicle's decision, the IDM vehicles' all at once (module docstring)."""
        self._commands = None
        carry, self._carry = self._carry, None
        split = self._split()
        road = self.straight_road() if split is not None else None
        if split is None or road is None or not split[0]:
            super().act()
            return
        idm_rows, other_rows = split
        vehicles = self.vehicles
        assert self._split_memo is not None  # set by _split
        key = self._split_memo[0]
        traffic = None
        if carry is not None and carry.key is key:
            traffic = _Traffic.carried(carry, vehicles, other_rows, self._split_arrays[1], road)
        else:
            if any(vehicles[row].route for row in idm_rows):
                super().act()
                return
            traffic = _Traffic.gather(vehicles, road)
        if traffic is None:
            super().act()
            return
        rows = self._split_arrays[0]
        acting = rows[~traffic.crashed[rows]]
        if traffic.reaches_lane_end(acting, road):
            super().act()
            return
        for row in other_rows:
            vehicles[row].act()
        decisions = _Decisions(traffic, road, acting, vehicles)
        steering, acceleration = decisions.apply(write=not self._carrying)
        self._commands = _Commands.of(key, traffic, decisions, steering, acceleration, self._carrying)

    # -- Road.step ------------------------------------------------------------------------------------------

    def step(self, dt: float) -> None:
        """Stock dynamics for every vehicle (the IDM vehicles' over arrays), then the stock collision checks."""
        split = self._split()
        road = self.straight_road() if split is not None else None
        if split is None or road is None or not split[0]:
            self._carry = None
            super().step(dt)
            return
        self.clear_coordinate_caches()
        vehicles = self.vehicles
        commands, self._commands = self._commands, None
        assert self._split_memo is not None  # set by _split
        key = self._split_memo[0]
        if commands is not None and commands.key is not key:
            commands = None
        moving = self._split_moving
        assert moving is not None  # set with the split
        rows = moving.rows
        state = fresh = None
        if commands is not None:
            state = commands.state_[rows]
            for j in moving.folded_at:  # a self-contained vehicle's command, as its own act wrote it
                action = moving.vehicles[j].action
                state[j, 5], state[j, 6] = action["steering"], action["acceleration"]
            if commands.unwritten is not None:
                fresh = commands.unwritten[rows].tolist()
        for row in moving.unfolded:
            vehicles[row].step(dt)
        stepped = _step_idm(moving.vehicles, road, dt, state, fresh, moving.timed)
        if commands is None:
            self._carry = None
            pairs = checked_pairs(vehicles, dt)
        else:
            carry = commands.after_step(rows, self._split_arrays[0], stepped, dt)
            for row in moving.unfolded:  # their own stock step moved them
                v = vehicles[row]
                carry.x[row], carry.y[row] = v.position
                carry.heading[row], carry.speed[row] = v.heading, v.speed
            body = commands.traffic.body
            pairs = _checked_pairs(carry.x, carry.y, carry.heading, carry.speed, body, dt)
            self._carry = carry if self._carrying and stepped.lanes is not None else None
        for i, j in pairs:
            vehicles[i].handle_collisions(vehicles[j], dt)
        kept = self._carry
        if kept is not None:
            for i, j in pairs:  # only handle_collisions writes a vehicle after the write-back
                kept.crashed[i], kept.crashed[j] = vehicles[i].crashed, vehicles[j].crashed


# -- state ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Commands:
    """What ``step`` reads from the vehicles right after ``act`` on the vector path, handed over as arrays.

    Between ``Road.act`` and ``Road.step`` of a sub-step nothing moves a vehicle: positions, speeds, headings and
    crash flags are the ones ``act`` gathered, and the commands are the ones it wrote. ``key`` is the road's
    vehicle-list memo key of that ``act``; ``step`` uses the hand-over only for the same key and consumes it
    (every ``act`` replaces or clears it), and otherwise reads the vehicles."""

    key: tuple[int, ...]
    state_: Array  # (n, 7): x, y, speed, heading, crashed, steering, acceleration; row = position in the list
    traffic: _Traffic  # what act gathered (or carried)
    target: Array  # every vehicle's target lane after act
    timer: Array  # every vehicle's lane-change timer after act
    unwritten: Array | None  # the acting rows, when act left their new action dicts for step to write

    @classmethod
    def of(
        cls,
        key: tuple[int, ...],
        traffic: _Traffic,
        decisions: _Decisions,
        steering: Array,
        acceleration: Array,
        deferred: bool,
    ) -> _Commands:
        rows = decisions.rows
        n = traffic.speed.size
        state = np.zeros((n, 7), dtype=np.float64)
        state[:, 0], state[:, 1] = traffic.x, traffic.y
        state[:, 2], state[:, 3], state[:, 4] = traffic.speed, traffic.heading, traffic.crashed
        state[rows, 5], state[rows, 6] = steering, acceleration  # crashed vehicles' commands are overridden
        unwritten = None
        if deferred:
            unwritten = np.zeros(n, dtype=bool)
            unwritten[rows] = True
        return cls(key, state, traffic, decisions.targets, decisions.timers, unwritten)

    def after_step(self, moved: Array, idm_rows: Array, stepped: _Stepped, dt: float) -> _Carry:
        """The state ``_step_idm`` just wrote into the ``moved`` rows, as arrays over every row (the other rows
        hold what ``act`` saw: the caller reads them afresh); the IDM rows' timers advanced by ``dt``."""
        t = self.traffic
        x, y, heading, speed = t.x.copy(), t.y.copy(), t.heading.copy(), t.speed.copy()
        lane, crashed, timer = t.lane.copy(), t.crashed.copy(), self.timer.copy()
        x[moved], y[moved], heading[moved], speed[moved] = stepped.x, stepped.y, stepped.heading, stepped.speed
        crashed[moved] = stepped.crashed
        timer[idm_rows] += dt
        if stepped.lanes is not None:
            lane[moved] = stepped.lanes
        return _Carry(self.key, x, y, heading, speed, lane, self.target, t.target_speed, t.delta, timer, crashed, t)


@dataclass(frozen=True)
class _Moving:
    """The rows the array step moves, memoised with the split: the IDM vehicles and the self-contained ones
    whose ``step`` is ``Vehicle.step`` with the same constants (the ego car), in list order (each vehicle's
    step reads only itself, so the order of the steps does not matter)."""

    rows: Array
    vehicles: list[Vehicle]
    timed: list[bool]  # IDMVehicle.step: the timer advances
    folded_at: list[int]  # positions in ``rows`` of the self-contained vehicles
    unfolded: list[int]  # rows of self-contained vehicles that step through their own method

    @classmethod
    def of(cls, vehicles: list[Vehicle], idm: list[int], other: list[int]) -> _Moving:
        folded = [row for row in other if _steps_like_idm(vehicles[row])]
        rows = sorted(idm + folded)
        idm_set, folded_set = set(idm), set(folded)
        return cls(
            rows=np.array(rows, dtype=np.intp),
            vehicles=[vehicles[row] for row in rows],
            timed=[row in idm_set for row in rows],
            folded_at=[j for j, row in enumerate(rows) if row in folded_set],
            unfolded=[row for row in other if row not in folded_set],
        )


@dataclass(frozen=True)
class _Carry:
    """Every vehicle's state after a ``step`` inside :meth:`VectorRoad.carried_state`, for the next ``act``: the
    IDM rows are the values just written into those vehicles, the other rows are read again by that ``act``."""

    key: tuple[int, ...]
    x: Array
    y: Array
    heading: Array
    speed: Array
    lane: Array
    target: Array
    target_speed: Array
    delta: Array
    timer: Array
    crashed: Array
    traffic: _Traffic  # the act's, for what no sub-step changes (enable_lane_change, the collision body)


def _read_rows(vehicles: list[Vehicle], road: StraightRoad) -> tuple[Array, Array, Array, Array] | None:
    """(lane, target lane, position (m, 2), scalars (m, 11)) of ``vehicles``; the scalars are heading, speed,
    target speed, DELTA, timer, crashed, enable_lane_change (the defaults of a vehicle without them), LENGTH,
    WIDTH, diagonal and check_collisions. None when a vehicle is not on one of the road's lanes."""
    lane_of, lanes = road.lane_of, road.lanes
    try:
        lane = [lane_of[v.lane_index] for v in vehicles]
        target = [lane_of[v.target_lane_index] for v in vehicles]
    except (KeyError, TypeError, AttributeError):
        return None
    if any(v.lane is not lanes[k] for v, k in zip(vehicles, lane, strict=True)):
        return None
    position = np.array([v.position for v in vehicles], dtype=np.float64)
    if position.shape != (len(vehicles), 2):
        return None
    default_delta = IDMVehicle.DELTA
    scalars = np.array(
        [
            (
                v.heading,
                v.speed,
                getattr(v, "target_speed", 0),
                getattr(v, "DELTA", default_delta),
                getattr(v, "timer", 0.0),
                v.crashed,
                getattr(v, "enable_lane_change", False),
                v.LENGTH,
                v.WIDTH,
                v.diagonal,
                v.check_collisions,
            )
            for v in vehicles
        ],
        dtype=np.float64,
    )
    return np.array(lane, dtype=np.intp), np.array(target, dtype=np.intp), position, scalars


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
    body: Array  # (n, 4): LENGTH, WIDTH, diagonal, check_collisions (the collision checks' inputs)
    s: Array  # (n, K) longitudinal coordinate on every lane
    r: Array  # (n, K) lateral coordinate on every lane
    cos: Array
    sin: Array

    @classmethod
    def gather(cls, vehicles: list[Vehicle], road: StraightRoad) -> _Traffic | None:
        """Read from the vehicles."""
        read = _read_rows(vehicles, road)
        if read is None:
            return None
        lane, target, position, scalars = read
        return cls._of(
            position[:, 0].copy(),
            position[:, 1].copy(),
            scalars[:, 0].copy(),
            scalars[:, 1].copy(),
            lane,
            target,
            scalars[:, 2].copy(),
            scalars[:, 3].copy(),
            scalars[:, 4].copy(),
            scalars[:, 5] != 0,
            scalars[:, 6] != 0,
            scalars[:, 7:].copy(),
            road,
        )

    @classmethod
    def carried(cls, carry: _Carry, vehicles: list[Vehicle], others: list[int], other_rows: Array, road: StraightRoad):
        """The carried state, with the ``other_rows`` (the self-contained vehicles, ``others`` as a list) read
        afresh."""
        x, y, heading, speed = carry.x, carry.y, carry.heading, carry.speed
        lane, target, target_speed, delta = carry.lane, carry.target.copy(), carry.target_speed, carry.delta
        timer, crashed, before = carry.timer, carry.crashed, carry.traffic
        lane_change, body = before.lane_change, before.body
        if others:
            read = _read_rows([vehicles[row] for row in others], road)
            if read is None:
                return None
            lane[other_rows], target[other_rows], position, scalars = read
            x[other_rows], y[other_rows] = position[:, 0], position[:, 1]
            heading[other_rows], speed[other_rows] = scalars[:, 0], scalars[:, 1]
            target_speed, delta = target_speed.copy(), delta.copy()
            target_speed[other_rows], delta[other_rows], timer[other_rows] = scalars[:, 2], scalars[:, 3], scalars[:, 4]
            crashed[other_rows] = scalars[:, 5] != 0
            lane_change, body = lane_change.copy(), body.copy()
            lane_change[other_rows] = scalars[:, 6] != 0
            body[other_rows] = scalars[:, 7:]
        return cls._of(x, y, heading, speed, lane, target, target_speed, delta, timer, crashed, lane_change, body, road)

    @classmethod
    def _of(cls, x, y, heading, speed, lane, target, target_speed, delta, timer, crashed, lane_change, body, road):
        if np.count_nonzero(~np.isfinite(x)) or np.count_nonzero(~np.isfinite(y)):
            return None
        s, r = road.coordinates(x, y)
        return cls(
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            lane=lane,
            target=target,
            target_speed=target_speed,
            delta=delta,
            timer=timer,
            crashed=crashed,
            lane_change=lane_change,
            body=body,
            s=s,
            r=r,
            cos=exactmath.cos(heading),
            sin=exactmath.sin(heading),
        )

    def reaches_lane_end(self, rows: Array, road: StraightRoad) -> bool:
        """Whether a vehicle of ``rows`` is past its target lane's end (``follow_road`` would pick a next lane)."""
        return bool(np.count_nonzero(self.s[rows, self.target[rows]] > road.length - road.vehicle_length / 2))


# -- vector forms of stock helpers --------------------------------------------------------------------------


def _clip(x: Array, low: float, high: float) -> Array:
    """``np.clip`` of each scalar, with its tie and NaN rules (see :func:`backend.envs.scalarclip.scalar_clip`),
    for ``low <= high`` (every call here): ``x`` itself (not a copy) when no element is outside the bounds."""
    below, above = x < low, x > high
    if not (np.count_nonzero(below) or np.count_nonzero(above)):
        return x  # a NaN compares false both ways and stays, as in the two np.where below
    low_bounded = np.where(below, low, x)
    return np.where(low_bounded > high, high, low_bounded)


def _not_zero(x: Array, eps: float = 1e-2) -> Array:
    """``highway_env.utils.not_zero`` of each element (``x`` itself, not a copy, when every ``|x| > eps``)."""
    large = np.abs(x) > eps
    if np.count_nonzero(large) == large.size:
        return x
    return np.where(large, x, np.where(x >= 0, eps, -eps))


def _wrap_to_pi(x: Array) -> Array:
    """``highway_env.utils.wrap_to_pi`` of each element."""
    shifted = x + np.pi
    return exactmath.remainder(shifted, _two_pi(shifted.shape)) - np.pi


@functools.lru_cache(maxsize=16)
def _two_pi(shape: tuple[int, ...]) -> Array:
    """An array of ``2 * np.pi`` (read-only; memoised, the shapes rarely change)."""
    array = np.full(shape, 2 * np.pi)
    array.flags.writeable = False
    return array


# -- Road.act for the IDM vehicles ----------------------------------------------------------------------------


class _Decisions:
    """One sub-step's IDM/MOBIL decisions and controller commands for the IDM vehicles (``IDMVehicle.act``)."""

    def __init__(self, traffic: _Traffic, road: StraightRoad, acting: Array, vehicles: list[Vehicle]) -> None:
        self.t = traffic
        self.road = road
        self.vehicles = vehicles
        self.rows = acting  # the IDM rows less the crashed vehicles, which do not act
        self.n = len(vehicles)
        s, r = traffic.s, traffic.r
        self.members = (np.abs(r) <= road.width / 2 + 1) & (
            (s >= -road.vehicle_length) & (s < road.length + road.vehicle_length)
        )
        self.front, self.rear = _neighbours(s, self.members)
        self.vx = traffic.speed * traffic.cos
        self.vy = traffic.speed * traffic.sin

    # the stock formulas, over arrays of (ego, front) pairs ------------------------------------------------

    def desired_gap(self, ego: Array, front: Array) -> Array:
        """``IDMVehicle.desired_gap(ego, front)`` per pair (projected)."""
        t = self.t
        relative = np.empty((ego.size, 2))
        np.subtract(self.vx[ego], self.vx[front], out=relative[:, 0])
        np.subtract(self.vy[ego], self.vy[front], out=relative[:, 1])
        direction = np.empty((ego.size, 2))
        direction[:, 0], direction[:, 1] = t.cos[ego], t.sin[ego]
        dv = exactmath.dot2(relative, direction)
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

    def apply(self, write: bool = True) -> tuple[Array, Array]:
        """Lane decisions in list order, then each acting vehicle's command (``IDMVehicle.act``): returns the
        steering and acceleration commands of the acting rows (``self.rows``), as written to the vehicles
        (``write``) or left for the ``step`` that follows to write (:class:`_Commands`)."""
        t, rows, n, lanes = self.t, self.rows, self.n, len(self.road.lanes)
        lane, target = t.lane, t.target
        changers = rows[t.lane_change[rows]]
        ongoing = changers[lane[changers] != target[changers]]
        deciders = changers[(lane[changers] == target[changers]) & (t.timer[changers] > IDMVehicle.LANE_CHANGE_DELAY)]

        # every acceleration this sub-step needs, in one batch: each vehicle behind its front vehicle on every
        # lane (IDM on the current and target lane; MOBIL's self_a and self_pred_a), then MOBIL's other terms
        mobil = _MobilCandidates(self, deciders)
        own_ego = _own_rows(n, lanes)
        accelerations = self.acceleration(
            np.concatenate([own_ego, mobil.egos]),
            np.concatenate([self.front.ravel(), mobil.fronts]),
            np.concatenate([t.delta[own_ego], mobil.deltas]),
        )
        behind_front = accelerations[: n * lanes].reshape(n, lanes)
        choice = mobil.choices(behind_front, accelerations[n * lanes :])
        blockers = self.abort_candidates(ongoing)

        live = target.tolist()
        lanes_now = lane.tolist()
        vehicles, indices = self.vehicles, self.road.indices
        choice_of = dict(zip(deciders.tolist(), choice.tolist(), strict=True))
        self.timers = t.timer.copy()
        self.timers[deciders] = 0.0  # change_lane_policy restarts the timer of every decider
        for row in changers.tolist():
            if lanes_now[row] != live[row]:
                goal = live[row]
                if any(live[v] == goal for v in blockers.get(row, ())):
                    live[row] = lanes_now[row]
                    vehicles[row].target_lane_index = vehicles[row].lane_index
            elif row in choice_of:
                vehicles[row].timer = 0
                chosen = choice_of[row]
                if chosen >= 0:
                    live[row] = chosen
                    vehicles[row].target_lane_index = indices[chosen]
        self.targets = np.array(live, dtype=np.intp)
        final = self.targets[rows]
        steering = self.steering(rows, final)
        own = lane[rows]
        current, on_target = behind_front[rows, own], behind_front[rows, final]
        # min(current, on_target) during a lane change, then the clip
        acceleration = np.where((own != final) & (on_target < current), on_target, current)
        acceleration = _clip(acceleration, -IDMVehicle.ACC_MAX, IDMVehicle.ACC_MAX)
        if write:
            for row, steer, accelerate in zip(rows.tolist(), list(steering), list(acceleration), strict=True):
                vehicles[row].action = {"steering": steer, "acceleration": accelerate}
        return steering, acceleration

    def abort_candidates(self, ongoing: Array) -> dict[int, list[int]]:
        """For each vehicle changing lane: the vehicles within its desired gap that would make it abort, were
        they heading for its target lane (``change_lane_policy``; the target test is done in list order)."""
        if ongoing.size == 0:
            return {}
        t, n = self.t, self.n
        ego = np.repeat(ongoing, n)
        other = np.arange(n * ongoing.size) % n
        lane = t.lane[ego]
        distance = t.s[other, lane] - t.s[ego, lane]
        gap = self.desired_gap(ego, other)
        close = ((other != ego) & (t.lane[other] != t.target[ego]) & (distance > 0) & (distance < gap)).reshape(
            ongoing.size, n
        )
        # every vehicle on this road is a ControlledVehicle (IDMVehicle or SELF_CONTAINED)
        return {row: np.flatnonzero(hits).tolist() for row, hits in zip(ongoing.tolist(), close, strict=True)}

    # commands ----------------------------------------------------------------------------------------------

    def steering(self, rows: Array, target: Array) -> Array:
        """``ControlledVehicle.steering_control(target lane)``, then ``IDMVehicle.act``'s clip, per vehicle.

        The lane heading ahead is the lane's heading: a straight lane's does not depend on the coordinate."""
        t = self.t
        lateral = t.r[rows, target]
        speed, heading = t.speed[rows], t.heading[rows]
        speed_not_zero = _not_zero(speed)
        lateral_speed_command = -IDMVehicle.KP_LATERAL * lateral
        heading_command = exactmath.arcsin(_clip(lateral_speed_command / speed_not_zero, -1, 1))
        heading_ref = self.road.heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = IDMVehicle.KP_HEADING * _wrap_to_pi(heading_ref - heading)
        slip_angle = exactmath.arcsin(_clip(IDMVehicle.LENGTH / 2 / speed_not_zero * heading_rate_command, -1, 1))
        steering_angle = exactmath.arctan(2 * exactmath.tan(slip_angle))
        limit = IDMVehicle.MAX_STEERING_ANGLE
        return _clip(steering_angle, -limit, limit)  # stock clips twice with the same bounds: the same value


class _MobilCandidates:
    """MOBIL (``IDMVehicle.mobil``) for every decider and side lane: the accelerations it needs beyond each
    vehicle's own behind its front vehicle, and the lane it picks (the last acceptable of left, right)."""

    def __init__(self, decisions: _Decisions, deciders: Array) -> None:
        t, road = decisions.t, decisions.road
        self.deciders = deciders
        lane = t.lane[deciders]
        left, right = lane - 1, lane + 1
        has = np.concatenate([left >= 0, right < len(road.lanes)])  # RoadNetwork.side_lanes order: left, right
        egos = np.concatenate([deciders, deciders])[has]
        sides = np.concatenate([left, right])[has]
        own = t.lane[egos]
        self.has, self.egos_, self.sides, self.own = has, egos, sides, own
        self.new_preceding, self.new_following = decisions.front[egos, sides], decisions.rear[egos, sides]
        self.old_preceding, self.old_following = decisions.front[egos, own], decisions.rear[egos, own]
        s, r = t.s[egos, sides], t.r[egos, sides]
        reachable = (np.abs(r) <= 2 * road.width) & ((s >= 0) & (s < road.length + road.vehicle_length))
        self.eligible = reachable & ~(np.abs(t.speed[egos]) < 1)
        # (new_following behind new_preceding), (new_following behind ego), (old_following behind ego),
        # (old_following behind old_preceding), each with the decider's DELTA
        self.egos = np.concatenate([self.new_following, self.new_following, self.old_following, self.old_following])
        self.fronts = np.concatenate([self.new_preceding, egos, egos, self.old_preceding])
        self.deltas = t.delta[np.concatenate([egos, egos, egos, egos])]

    def choices(self, behind_front: Array, extra: Array) -> Array:
        """The chosen lane of each decider, -1 for none."""
        egos, m = self.egos_, self.egos_.size
        choice = np.full(self.deciders.size, -1, dtype=np.intp)
        if m == 0:
            return choice
        new_following_a, new_following_pred_a, old_following_a, old_following_pred_a = extra.reshape(4, m)
        self_pred_a = behind_front[egos, self.sides]
        self_a = behind_front[egos, self.own]
        jerk = (
            self_pred_a
            - self_a
            + IDMVehicle.POLITENESS * (new_following_pred_a - new_following_a + old_following_pred_a - old_following_a)
        )
        accept = (
            self.eligible
            & ~(new_following_pred_a < -IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED)
            & ~(jerk < IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN)
        )
        every = np.arange(self.deciders.size)
        slot = np.concatenate([every, every])[self.has]
        lefts = int(self.has[: self.deciders.size].sum())
        for part in (slice(0, lefts), slice(lefts, m)):  # right is decided after left, and wins
            chosen = accept[part]
            choice[slot[part][chosen]] = self.sides[part][chosen]
        return choice


def _neighbours(s: Array, members: Array) -> tuple[Array, Array]:
    """Front and rear vehicle (row, -1 for none) of every vehicle on every lane, with the stock tie rules.

    All lanes are searched at once: every coordinate is replaced by its rank among all coordinates (equal
    coordinates, equal ranks), so (lane, rank) is one exact integer key. ``s[i, k]`` is vehicle i's
    coordinate on lane k, which is both its query and, when it is a member of lane k, its key there; so a
    query meets the querying vehicle only in the run of keys equal to its own, never among the smaller ones.
    """
    n, lanes = s.shape
    lane_offset, query_lane, query_row = _query_layout(n, lanes)
    # lane-major entries k * n + i; when every lane starts at the same x, a vehicle's coordinate is the same on
    # every lane and one column is ranked (ranks within a lane compare as the ranks among all coordinates do;
    # NaNs take the general path)
    same_on_every_lane = not np.count_nonzero(s != s[:, :1])  # a NaN differs from itself: general path
    key = _ranks(s[:, 0])[query_row] if same_on_every_lane else _ranks(s.T.ravel())
    key += lane_offset

    member_at = members.T.ravel().nonzero()[0]  # by lane, then list order
    m = member_at.size
    if m == 0:
        none = np.full((n, lanes), -1, dtype=np.intp)
        return none, none.copy()
    member_keys = key[member_at]
    order = member_keys.argsort(kind="stable")  # stable: equal keys stay in list order
    sorted_keys = member_keys[order]
    who = member_at[order] % n
    lane_of = member_at[order] // n
    starts_run = np.empty(m, dtype=bool)
    starts_run[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=starts_run[1:])
    run_starts = starts_run.nonzero()[0]
    run_ends = np.empty_like(run_starts)
    np.subtract(run_starts[1:], 1, out=run_ends[:-1])
    run_ends[-1] = m - 1
    run = starts_run.cumsum() - 1
    run_first, run_last = run_starts[run], run_ends[run]

    at = sorted_keys.searchsorted(key, side="left")  # first key >= the query: the start of a run
    below = np.maximum(at - 1, 0)
    rear = np.where((at > 0) & (lane_of[below] == query_lane), who[run_first[below]], -1)
    here = np.minimum(at, m - 1)
    last = run_last[here]
    front = np.where((at < m) & (lane_of[here] == query_lane), who[last], -1)
    itself = front == query_row
    if np.count_nonzero(itself):
        same_run = itself & (last > here)  # another vehicle shares the run: the one before, in list order
        front[same_run] = who[last[same_run] - 1]
        alone = (itself & ~same_run).nonzero()[0]  # the next run on the same lane, if any
        following = np.minimum(last[alone] + 1, m - 1)
        beyond = (last[alone] + 1 < m) & (lane_of[following] == query_lane[alone])
        front[alone] = np.where(beyond, who[run_last[following]], -1)
    return front.reshape(lanes, n).T.copy(), rear.reshape(lanes, n).T.copy()


def _ranks(values: Array) -> Array:
    """Each value's rank among the distinct values (equal values, equal ranks), as intp."""
    by_value = values.argsort()
    ordered = values[by_value]
    distinct = np.empty(values.size, dtype=np.intp)
    distinct[0] = 0
    np.cumsum(ordered[1:] != ordered[:-1], out=distinct[1:])
    rank = np.empty(values.size, dtype=np.intp)
    rank[by_value] = distinct
    return rank


@functools.lru_cache(maxsize=16)
def _query_layout(n: int, lanes: int) -> tuple[Array, Array, Array]:
    """For the lane-major entries k * n + i of :func:`_neighbours`: the key offset of lane k (n * lanes * k,
    above any rank), k and i (read-only; memoised, the shape rarely changes)."""
    lane = np.repeat(np.arange(lanes), n)
    arrays = (lane * (n * lanes), lane, np.tile(np.arange(n), lanes))
    for array in arrays:
        array.flags.writeable = False
    return arrays


@functools.lru_cache(maxsize=16)
def _own_rows(n: int, lanes: int) -> Array:
    """Row i repeated once per lane (i * lanes + k -> i), read-only: the ego of each (vehicle, lane) entry."""
    rows = np.repeat(np.arange(n), lanes)
    rows.flags.writeable = False
    return rows


# -- Road.step for the IDM vehicles -----------------------------------------------------------------------------


def _vehicle_state(vehicles: list[Vehicle]) -> Array:
    """Each vehicle's (x, y, speed, heading, crashed, steering, acceleration) as ``Vehicle.step`` reads them."""
    return np.array(
        [
            (
                v.position[0],
                v.position[1],
                v.speed,
                v.heading,
                v.crashed,
                v.action["steering"],
                v.action["acceleration"],
            )
            for v in vehicles
        ],
        dtype=np.float64,
    )


@dataclass(frozen=True)
class _Stepped:
    """What :func:`_step_idm` wrote into its vehicles, in their order."""

    x: Array
    y: Array
    heading: Array
    speed: Array
    crashed: Array
    lanes: list[int] | None  # each vehicle's lane number, None when ``on_state_update`` chose them


def _step_idm(
    vehicles: list[Vehicle],
    road: StraightRoad,
    dt: float,
    state: Array | None = None,
    fresh: list[bool] | None = None,
    timed: list[bool] | None = None,
) -> _Stepped:
    """``IDMVehicle.step(dt)`` of every vehicle: clip the command, bicycle model, closest lane (stock order).

    ``state`` is the vehicles' (x, y, speed, heading, crashed, steering, acceleration) when the caller has it
    (:class:`_Commands`); otherwise it is read from the vehicles. ``fresh`` marks the vehicles whose ``act``
    left its new action dict unwritten: they get a new dict (as stock's ``act`` makes one, which its ``step``
    then clips in place); the others' dicts are clipped in place. ``timed`` marks the vehicles whose timer
    advances (``IDMVehicle.step``; all when None); the others step as ``Vehicle.step``. Returns what it wrote."""
    if state is None:
        state = _vehicle_state(vehicles)
    x, y, speed, heading, crashed, steering, command = state.T
    crashed = crashed != 0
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
    new_x = x + speed * exactmath.cos(course) * dt
    new_y = y + speed * exactmath.sin(course) * dt
    impacts = [(row, v.impact) for row, v in enumerate(vehicles) if v.impact is not None]
    for row, impact in impacts:
        new_x[row] += impact[0]
        new_y[row] += impact[1]
    new_heading = heading + speed * exactmath.sin(beta) / (IDMVehicle.LENGTH / 2) * dt
    new_speed = speed + command * dt
    found = _closest_lanes(new_x, new_y, new_heading, road)
    closest: list[int | None] = [None] * len(vehicles) if found is None else list(found)
    indices, lanes = road.indices, road.lanes
    m = len(vehicles)
    for v, steer, accelerate, px, py, h, sp, k, new, tick in zip(
        vehicles,
        steering.tolist(),
        command.tolist(),
        new_x.tolist(),
        new_y.tolist(),
        list(new_heading),
        new_speed.tolist(),
        closest,
        [False] * m if fresh is None else fresh,
        [True] * m if timed is None else timed,
        strict=True,
    ):
        if tick:
            v.timer += dt
        if new:
            v.action = {"steering": steer, "acceleration": accelerate}
        else:
            action = v.action
            action["steering"] = steer
            action["acceleration"] = accelerate
        position = v.position
        position[0] = px
        position[1] = py
        v.heading = h
        v.speed = sp
        if k is None:
            v.on_state_update()
        else:
            v.lane_index = indices[k]
            v.lane = lanes[k]
    for row, _ in impacts:
        vehicles[row].crashed = True
        vehicles[row].impact = None
        crashed[row] = True
    return _Stepped(new_x, new_y, new_heading, new_speed, crashed, found)


def _closest_lanes(x: Array, y: Array, heading: Array, road: StraightRoad) -> list[int] | None:
    """``Vehicle.on_state_update``'s lane of each vehicle: the closest in position and heading (first minimum),
    as :class:`~backend.envs.fastroad.FastRoadNetwork` computes it; None when a distance is NaN."""
    s, r = road.coordinates(x, y)
    angle = np.abs(_wrap_to_pi(heading - road.heading))
    beyond = s - road.length
    before = 0.0 - s
    distance = np.abs(r) + np.where(beyond < 0, 0.0, beyond) + np.where(before < 0, 0.0, before) + 1.0 * angle[:, None]
    if np.count_nonzero(np.isnan(distance)):
        return None
    return distance.argmin(axis=1).tolist()


# -- collisions ---------------------------------------------------------------------------------------------

#: [m] a pair whose rectangles (the first one swept by the relative displacement of a sub-step) are this far
#: apart along an edge normal of the first is left out: stock's own rounding is some 1e-10 m at these distances
SEPARATION_MARGIN = 1e-6


def checked_pairs(vehicles: list[Vehicle], dt: float) -> list[tuple[int, int]]:
    """The pairs (i < j), in lexicographic order, on which ``handle_collisions`` may do anything.

    :func:`~backend.envs.fastroad.candidate_pairs`' broad phase (the same bound, computed here over the same
    gathered arrays), less the pairs where neither vehicle checks collisions, less the pairs that the
    separating-axis test of ``utils.are_polygons_intersecting`` provably separates, both now and after the
    relative displacement, along an edge normal of the first vehicle's rectangle, by more than
    :data:`SEPARATION_MARGIN` (then stock finds ``intersecting`` and ``will_intersect`` both false and the call
    changes nothing). Cars side by side on adjacent lanes are such pairs. One gather of every vehicle, one pass
    over all pairs: no per-pair Python.
    """
    if len(vehicles) < 2:
        return []
    state = np.array(
        [
            (p[0], p[1], v.heading, v.speed, v.LENGTH, v.WIDTH, v.diagonal, v.check_collisions)
            for v in vehicles
            for p in (v.position,)
        ],
        dtype=np.float64,
    )
    x, y, heading, speed = state[:, :4].T
    return _checked_pairs(x, y, heading, speed, state[:, 4:], dt)


def _checked_pairs(x: Array, y: Array, heading: Array, speed: Array, body: Array, dt: float) -> list[tuple[int, int]]:
    """:func:`checked_pairs` of the vehicles with these positions, headings, speeds and (n, 4) bodies (LENGTH,
    WIDTH, diagonal, check_collisions), as the vehicles hold them."""
    if x.size < 2:
        return []
    checks = body[:, 3] != 0
    if not np.count_nonzero(checks):
        return []
    length, width, diagonal = body[:, 0], body[:, 1], body[:, 2]
    reach = np.maximum(speed, 0.0) * dt
    first, second = _broad_phase(x, y, diagonal, reach, checks)
    if first.size == 0:
        return []
    cos, sin = np.cos(heading), np.sin(heading)
    cos_a, sin_a, cos_b, sin_b = cos[first], sin[first], cos[second], sin[second]
    speed_a, speed_b = speed[first], speed[second]
    relative_x = (speed_a * cos_a - speed_b * cos_b) * dt
    relative_y = (speed_a * sin_a - speed_b * sin_b) * dt
    gap_x, gap_y = x[second] - x[first], y[second] - y[first]
    half_length_b, half_width_b = length[second] / 2, width[second] / 2
    separated = np.zeros(first.size, dtype=bool)
    for axis_x, axis_y, half_a in ((cos_a, sin_a, length[first] / 2), (-sin_a, cos_a, width[first] / 2)):
        centre_gap = np.abs(gap_x * axis_x + gap_y * axis_y)
        half_b = half_length_b * np.abs(cos_b * axis_x + sin_b * axis_y) + half_width_b * np.abs(
            -sin_b * axis_x + cos_b * axis_y
        )
        sweep = np.abs(relative_x * axis_x + relative_y * axis_y)
        separated |= centre_gap - half_a - half_b - sweep > SEPARATION_MARGIN
    keep = ~separated
    return list(zip(first[keep].tolist(), second[keep].tolist(), strict=True))


def _broad_phase(x: Array, y: Array, diagonal: Array, reach: Array, checks: Array) -> tuple[Array, Array]:
    """The pairs (i < j) that :func:`~backend.envs.fastroad.candidate_pairs` keeps and in which a vehicle checks
    collisions, in lexicographic order, as two index arrays.

    Sort and sweep instead of all n^2 pairs: the pairs within the widest bound of any pair along x (the bound's
    arithmetic is monotone in its non-negative inputs, and the window is wider still by far more than the
    rounding of ``x + window``), then ``candidate_pairs``' own test, operand for operand, on those."""
    n = x.size
    if np.count_nonzero(~np.isfinite(x)) or np.count_nonzero(~np.isfinite(y)):
        return _all_pairs(x, y, diagonal, reach, checks)
    relative_slack, absolute_slack = BROAD_PHASE_SLACK
    widest_diagonal, widest_reach = diagonal.max(), reach.max()
    widest = ((widest_diagonal + widest_diagonal) / 2 + widest_reach) * (1 + relative_slack) + absolute_slack
    window = widest * (1 + 1e-9) + 1e-9
    order = x.argsort(kind="stable")
    xs = x[order]
    counts = xs.searchsorted(xs + window, side="right") - np.arange(1, n + 1)  # partners after each, in x
    total = int(counts.sum())
    if total == 0:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    low = np.repeat(np.arange(n), counts)
    high = low + 1 + np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    a, b = order[low], order[high]
    first, second = np.minimum(a, b), np.maximum(a, b)
    bound = ((diagonal[first] + diagonal[second]) / 2 + reach[first]) * (1 + relative_slack) + absolute_slack
    close = (np.abs(x[second] - x[first]) <= bound) & (np.abs(y[second] - y[first]) <= bound)
    close &= checks[first] | checks[second]
    first, second = first[close], second[close]
    lexicographic = (first * n + second).argsort()
    return first[lexicographic], second[lexicographic]


def _all_pairs(x: Array, y: Array, diagonal: Array, reach: Array, checks: Array) -> tuple[Array, Array]:
    """:func:`_broad_phase` over all n^2 pairs (positions that are not all finite)."""
    radius = (diagonal[:, None] + diagonal[None, :]) / 2 + reach[:, None]
    relative_slack, absolute_slack = BROAD_PHASE_SLACK
    bound = radius * (1 + relative_slack) + absolute_slack
    close = (np.abs(x[None, :] - x[:, None]) <= bound) & (np.abs(y[None, :] - y[:, None]) <= bound)
    close &= checks[:, None] | checks[None, :]
    close &= _upper_triangle(x.size)
    first, second = np.nonzero(close)
    return first, second


_UPPER: dict[int, Array] = {}


def _upper_triangle(n: int) -> Array:
    """The (n, n) mask of i < j (memoised per n: the number of vehicles rarely changes)."""
    mask = _UPPER.get(n)
    if mask is None:
        mask = _UPPER[n] = np.triu(np.ones((n, n), dtype=bool), k=1)
    return mask
