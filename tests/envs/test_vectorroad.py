"""The vectorised road equals stock highway-env bit for bit: whole episodes, neighbour queries, lane
coordinates, the scalar fall-backs, and whichever form each exact-math kernel takes."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from highway_env import utils
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle, LinearVehicle
from highway_env.vehicle.kinematics import Vehicle
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.envs import exactmath
from backend.envs.fastroad import FastRoad
from backend.envs.highway import InterjectHighwayEnv, traffic_state
from backend.envs.vectorroad import (
    StraightRoad,
    VectorRoad,
    _all_pairs,
    _broad_phase,
    _clip,
    _neighbours,
    _not_zero,
    _Traffic,
)
from tests.envs.equivalence import ALL_SEEDS, CI_SEEDS, assert_episodes_equal, decision_state

DEFAULT_SEEDS = (0, 1)


@pytest.mark.parametrize("seed", DEFAULT_SEEDS)
def test_vector_road_equals_stock_over_an_episode(seed: int) -> None:
    # A whole 40 s episode on stock highway-env and on the vectorised road (about 15 s of CPU per seed, most of
    # it the stock side), every vehicle compared after every sub-step.
    assert_episodes_equal(seed, InterjectHighwayEnv(fast=True))


@pytest.mark.expensive
@pytest.mark.parametrize(
    "seed", [pytest.param(seed, marks=pytest.mark.ci_subset) if seed in CI_SEEDS else seed for seed in ALL_SEEDS]
)
def test_vector_road_equals_stock_over_100_episodes(seed: int) -> None:
    assert_episodes_equal(seed, InterjectHighwayEnv(fast=True))


def test_the_paper_env_takes_the_vector_path_at_every_sub_step(monkeypatch: pytest.MonkeyPatch) -> None:
    fallbacks: list[str] = []
    monkeypatch.setattr(FastRoad, "act", lambda self: fallbacks.append("act"))
    monkeypatch.setattr(FastRoad, "step", lambda self, dt: fallbacks.append("step"))
    env = InterjectHighwayEnv(fast=True)
    env.reset(seed=3)
    assert type(env.road) is VectorRoad
    for action in (1, 0, 3, 2, 4, 1):
        env.step(action)
    assert fallbacks == []


def test_a_policy_step_reads_the_vehicles_once_and_carries_them_between_its_sub_steps(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    reads: list[int] = []
    gather = _Traffic.gather.__func__

    def counted(cls, vehicles, road):
        reads.append(len(vehicles))
        return gather(cls, vehicles, road)

    monkeypatch.setattr(_Traffic, "gather", classmethod(counted))
    env = InterjectHighwayEnv(fast=True)
    env.reset(seed=3)
    for action in (1, 0, 3, 2, 4, 1):
        env.step(action)
    assert len(reads) == 6  # the first sub-step of each policy step; the other 14 take the carried arrays
    assert env.road._carrying is False and env.road._carry is None


def test_the_ego_car_moves_with_the_traffic_arrays(monkeypatch: pytest.MonkeyPatch) -> None:
    # The ego car's act is its own; its step is Vehicle.step with IDMVehicle's constants, so the array step moves
    # it with the traffic (the episode tests prove it the stock move).
    stepped: list[str] = []
    stock_step = Vehicle.step

    def counted(self, dt):
        stepped.append(type(self).__name__)
        stock_step(self, dt)

    monkeypatch.setattr(Vehicle, "step", counted)
    env = InterjectHighwayEnv(fast=True)
    env.reset(seed=3)
    for action in (1, 0, 3):
        env.step(action)
    assert stepped == []


def test_a_vehicle_changed_between_policy_steps_is_read_again() -> None:
    # Outside a policy step anyone may write a vehicle (here: speed, heading and target lane of several cars);
    # the next policy step must start from the vehicles, not from arrays carried over from the last one.
    stock, vector = InterjectHighwayEnv(fast=False), InterjectHighwayEnv(fast=True)
    for env in (stock, vector):
        env.reset(seed=4)
    for step, action in enumerate([1, 1, 0, 2, 1, 1, 3, 1]):
        for env in (stock, vector):
            if step % 2 == 1:
                network = env.road.network
                for k, v in enumerate(env.road.vehicles[1:6]):
                    v.speed += 1.5 * (k - 2)
                    v.heading += 0.01
                    v.target_lane_index = network.get_closest_lane_index(v.position + np.array([0.0, 4.0]), 0.0)
            env.step(action)
        assert np.array_equal(traffic_state(stock.road), traffic_state(vector.road)), step
        assert decision_state(stock.road) == decision_state(vector.road), step


def test_a_copy_of_the_road_carries_nothing_over() -> None:
    env = InterjectHighwayEnv(fast=True)
    env.reset(seed=1)
    road = env.road
    with road.carried_state():
        road.act()
        road.step(1 / 15)
        assert road._carry is not None
        copied = copy.deepcopy(road)
    assert road._carry is None and not road._carrying
    assert copied._carry is None and copied._commands is None and not copied._carrying


@pytest.mark.parametrize("mode", ["math", "scalar"])
def test_every_kernel_form_gives_the_stock_episode(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # The forms a CPU whose SIMD rounds differently would get: they too must reproduce stock highway-env.
    for kernel in exactmath.KERNELS:
        monkeypatch.setattr(kernel, "mode", "scalar" if isinstance(kernel, exactmath.DotKernel) else mode)
    assert_episodes_equal(2, InterjectHighwayEnv(fast=True), steps=6)


def _road_with(vehicles: list[tuple[type[IDMVehicle], float, float, float]], road_class: type[Road]) -> Road:
    road = road_class(network=RoadNetwork.straight_road_network(4, speed_limit=30), np_random=np.random.default_rng(0))
    for kind, x, y, speed in vehicles:
        vehicle = kind(road, np.array([x, y]), 0.0, speed)
        vehicle.randomize_behavior()
        road.vehicles.append(vehicle)
    return road


def _run_both(vehicles: list[tuple[type[IDMVehicle], float, float, float]], sub_steps: int = 30) -> None:
    stock, vector = _road_with(vehicles, Road), _road_with(vehicles, VectorRoad)
    for _ in range(sub_steps):
        for road in (stock, vector):
            road.act()
            road.step(1 / 15)
        assert np.array_equal(traffic_state(stock), traffic_state(vector))
        assert decision_state(stock) == decision_state(vector)


def test_a_vehicle_class_it_does_not_vectorise_sends_the_road_down_the_scalar_path() -> None:
    _run_both([(IDMVehicle, 10.0, 0.0, 25.0), (LinearVehicle, 30.0, 4.0, 22.0), (IDMVehicle, 45.0, 0.0, 20.0)])


def test_an_instance_override_of_a_model_constant_is_honoured() -> None:
    stock, vector = (
        _road_with([(IDMVehicle, 10.0, 0.0, 28.0), (IDMVehicle, 25.0, 0.0, 20.0)], kind) for kind in (Road, VectorRoad)
    )
    for road in (stock, vector):
        road.vehicles[0].POLITENESS = 0.5
        road.vehicles[0].LANE_CHANGE_MIN_ACC_GAIN = -1.0
    for _ in range(40):
        for road in (stock, vector):
            road.act()
            road.step(1 / 15)
        assert np.array_equal(traffic_state(stock), traffic_state(vector))


def test_dense_close_traffic_with_lane_changes_and_aborts_equals_stock() -> None:
    # Cars packed on two lanes at different speeds: MOBIL fires, some changes are aborted, some cars crash.
    rng = np.random.default_rng(5)
    cars = [
        (IDMVehicle, float(x), float(4 * lane), float(speed))
        for x, lane, speed in zip(
            np.sort(rng.uniform(0, 120, 24)), rng.integers(0, 2, 24), rng.uniform(15, 30, 24), strict=True
        )
    ]
    _run_both(cars, sub_steps=90)


def staggered_network(stagger: float) -> RoadNetwork:
    """Four parallel lanes of equal length along x, lane k starting at x = k * stagger."""
    network = RoadNetwork()
    for k in range(4):
        start = np.array([k * stagger, 4.0 * k])
        network.add_lane("0", "1", StraightLane(start, start + np.array([10000.0, 0.0]), width=4.0, speed_limit=30))
    return network


def tie_heavy_road(slots: list[tuple[int, int, float]], stagger: float = 0.0) -> Road:
    """A road with cars on a coarse grid of positions, so that many share a longitudinal coordinate (with a
    ``stagger``, lanes start at different x: coordinates differ per lane and every one is ranked)."""
    network = RoadNetwork.straight_road_network(4, speed_limit=30) if stagger == 0.0 else staggered_network(stagger)
    road = VectorRoad(network=network)
    for lane, slot, lateral in slots:
        position = np.array([100.0 + 2.5 * slot, 4.0 * lane + lateral])
        road.vehicles.append(IDMVehicle(road, position, 0.0, 25.0))
    return road


@settings(max_examples=40, deadline=None)
@given(
    slots=st.lists(
        st.tuples(st.integers(0, 3), st.integers(0, 6), st.sampled_from([0.0, 0.0, 1.5, -2.9, 2.9, 6.5])),
        min_size=1,
        max_size=25,
    )
)
@pytest.mark.parametrize("stagger", [0.0, 2.5, 0.7])
def test_neighbour_tables_keep_the_stock_tie_rules(slots: list[tuple[int, int, float]], stagger: float) -> None:
    road = tie_heavy_road(slots, stagger)
    straight = road.straight_road()
    assert straight is not None
    x = np.array([v.position[0] for v in road.vehicles])
    y = np.array([v.position[1] for v in road.vehicles])
    s, r = straight.coordinates(x, y)
    members = (np.abs(r) <= straight.width / 2 + 1) & (s >= -5) & (s < straight.length + 5)
    front, rear = _neighbours(s, members)
    for i, vehicle in enumerate(road.vehicles):
        for k, index in enumerate(straight.indices):
            stock_front, stock_rear = Road.neighbour_vehicles(road, vehicle, index)
            assert (road.vehicles[front[i, k]] if front[i, k] >= 0 else None) is stock_front
            assert (road.vehicles[rear[i, k]] if rear[i, k] >= 0 else None) is stock_rear


@settings(max_examples=100, deadline=None)
@given(
    x=st.one_of(st.floats(-20, 600), st.sampled_from([0.0, -0.0, 1e-300, -1e-300])),
    y=st.one_of(st.floats(-6, 18), st.sampled_from([0.0, -0.0, 4.0, 8.0, 12.0, 2.0, -1e-300])),
)
def test_lane_coordinates_equal_the_stock_lanes(x: float, y: float) -> None:
    network = RoadNetwork.straight_road_network(4, speed_limit=30)
    straight = StraightRoad.of(VectorRoad(network=network).network)
    assert straight is not None
    s, r = straight.coordinates(np.array([x]), np.array([y]))
    for k, lane in enumerate(network.lanes_list()):
        expected = lane.local_coordinates(np.array([x, y]))
        got = (s[0, k], r[0, k])
        assert got == expected and [np.signbit(v) for v in got] == [np.signbit(v) for v in expected]


def test_a_road_of_several_segments_is_not_a_straight_road() -> None:
    network = RoadNetwork.straight_road_network(2, speed_limit=30)
    RoadNetwork.straight_road_network(2, start=10000.0, speed_limit=30, nodes_str=("1", "2"), net=network)
    assert StraightRoad.of(VectorRoad(network=network).network) is None


def test_the_sort_and_sweep_broad_phase_keeps_the_all_pairs_set_in_order() -> None:
    # Random traffic of every density, some on a 1 m grid (equal x), some vehicles that do not check collisions.
    rng = np.random.default_rng(11)
    for trial in range(400):
        n = int(rng.integers(2, 60))
        x = rng.uniform(0.0, float(rng.choice([20.0, 200.0, 2000.0])), n)
        if trial % 4 == 0:
            x = np.round(x)
        y = rng.choice([0.0, 4.0, 8.0, 12.0], n) + rng.normal(0.0, float(rng.choice([0.0, 0.5])), n)
        diagonal = np.full(n, np.sqrt(5.0**2 + 2.0**2))
        reach = np.maximum(rng.normal(25.0, 5.0, n), 0.0) / 15
        checks = rng.random(n) < 0.9
        swept, every = _broad_phase(x, y, diagonal, reach, checks), _all_pairs(x, y, diagonal, reach, checks)
        assert np.array_equal(swept[0], every[0]) and np.array_equal(swept[1], every[1]), trial
    # the bound is (5.4 + 5.4) / 2 + 2.0 = 7.4 m: cars 7 m apart are a pair, cars 30 m or 37 m apart are not
    close = _all_pairs(np.array([0.0, 7.0, 37.0]), np.zeros(3), np.full(3, 5.4), np.full(3, 2.0), np.ones(3, bool))
    assert (close[0].tolist(), close[1].tolist()) == ([0], [1])


def test_the_clip_and_not_zero_shortcuts_equal_numpy_on_each_scalar() -> None:
    rng = np.random.default_rng(3)
    special = [0.0, -0.0, np.nan, np.inf, -np.inf, 1.0, -1.0, 0.01, -0.01, 1e-300, np.pi / 4, -np.pi / 4]
    values = np.concatenate([rng.normal(0.0, 2.0, 3000), special])
    for low, high in [(-1, 1), (0, 30), (-np.pi / 4, np.pi / 4), (-6.0, 6.0)]:
        for x in (values, np.clip(values, low, high), values[:3]):  # some to clip, none to clip, a few
            expected = np.array([np.clip(v, low, high) for v in x])
            assert exactmath._same(_clip(x.copy(), low, high), expected), (low, high)
    for x in (values, values + 5, np.abs(values) + 1):
        assert exactmath._same(_not_zero(x.copy()), np.array([utils.not_zero(v) for v in x], dtype=np.float64))
