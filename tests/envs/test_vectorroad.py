"""The vectorised road equals stock highway-env bit for bit: whole episodes, neighbour queries, lane
coordinates, the scalar fall-backs, and whichever form each exact-math kernel takes."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle, LinearVehicle
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.envs import exactmath
from backend.envs.fastroad import FastRoad
from backend.envs.highway import InterjectHighwayEnv, traffic_state
from backend.envs.vectorroad import StraightRoad, VectorRoad, _neighbours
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


def tie_heavy_road(slots: list[tuple[int, int, float]]) -> Road:
    """A road with cars on a coarse grid of positions, so that many share a longitudinal coordinate."""
    road = VectorRoad(network=RoadNetwork.straight_road_network(4, speed_limit=30))
    for lane, slot, lateral in slots:
        position = np.array([100.0 + 2.5 * slot, 4.0 * lane + lateral])
        road.vehicles.append(IDMVehicle(road, position, 0.0, 25.0))
    return road


@settings(max_examples=60, deadline=None)
@given(
    slots=st.lists(
        st.tuples(st.integers(0, 3), st.integers(0, 6), st.sampled_from([0.0, 0.0, 1.5, -2.9, 2.9, 6.5])),
        min_size=1,
        max_size=25,
    )
)
def test_neighbour_tables_keep_the_stock_tie_rules(slots: list[tuple[int, int, float]]) -> None:
    road = tie_heavy_road(slots)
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
