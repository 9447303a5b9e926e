"""The scalar fast road equals stock highway-env bit for bit, query by query and over whole episodes."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.envs.fastroad import CachedStraightLane, FastRoad, candidate_pairs
from backend.envs.highway import PAPER_CONFIG, InterjectHighwayEnv, traffic_state
from tests.envs.equivalence import ALL_SEEDS, CI_SEEDS, ScalarFastEnv, assert_episodes_equal

DEFAULT_SEEDS = (0, 1)


@pytest.mark.parametrize("seed", DEFAULT_SEEDS)
def test_fast_road_equals_stock_over_an_episode(seed: int) -> None:
    # About 15 s of CPU per seed (a minute on a loaded machine): a whole 40 s episode on stock highway-env and
    # on the fast road, every vehicle compared after every sub-step; a shorter episode misses late lane changes.
    assert_episodes_equal(seed, ScalarFastEnv(fast=True))


@pytest.mark.expensive
@pytest.mark.parametrize(
    "seed", [pytest.param(seed, marks=pytest.mark.ci_subset) if seed in CI_SEEDS else seed for seed in ALL_SEEDS]
)
def test_fast_road_equals_stock_over_100_episodes(seed: int) -> None:
    assert_episodes_equal(seed, ScalarFastEnv(fast=True))


def test_stock_path_is_highway_envs_own_highway() -> None:
    reference = gym.make("highway-v0", config=dict(PAPER_CONFIG)).unwrapped
    ours = InterjectHighwayEnv(fast=False)
    reference.reset(seed=4)
    ours.reset(seed=4)
    for action in (1, 3, 0, 1, 4):
        obs_reference, *_ = reference.step(action)
        obs_ours, *_ = ours.step(action)
        assert np.array_equal(traffic_state(reference.road), traffic_state(ours.road))
        assert np.array_equal(obs_reference, obs_ours)


def tie_heavy_road(slots: list[tuple[int, int, float]], road_class: type[Road]) -> Road:
    """A road with cars on a coarse grid of positions, so that many share a longitudinal coordinate."""
    road = road_class(network=RoadNetwork.straight_road_network(4, speed_limit=30))
    for lane, slot, lateral in slots:
        position = np.array([100.0 + 2.5 * slot, 4.0 * lane + lateral])
        road.vehicles.append(IDMVehicle(road, position, 0.0, 25.0))
    return road


slot_lists = st.lists(
    st.tuples(st.integers(0, 3), st.integers(0, 6), st.sampled_from([0.0, 0.0, 1.5, -2.9, 2.9, 6.5])),
    min_size=1,
    max_size=25,
)


@settings(max_examples=60, deadline=None)
@given(slots=slot_lists)
def test_neighbour_queries_keep_the_stock_tie_rules(slots: list[tuple[int, int, float]]) -> None:
    road = tie_heavy_road(slots, FastRoad)
    lanes = [("0", "1", k) for k in range(4)]
    stock_answers = [[Road.neighbour_vehicles(road, v, lane) for lane in lanes] for v in road.vehicles]
    with road.frozen_positions():
        fast_answers = [[road.neighbour_vehicles(v, lane) for lane in lanes] for v in road.vehicles]
    for stock_row, fast_row in zip(stock_answers, fast_answers, strict=True):
        for (front_a, rear_a), (front_b, rear_b) in zip(stock_row, fast_row, strict=True):
            assert front_a is front_b and rear_a is rear_b


@settings(max_examples=60, deadline=None)
@given(
    data=st.lists(
        st.tuples(st.floats(0, 60), st.floats(-2, 14), st.floats(-5, 40), st.sampled_from([2.0, 5.385164807134504])),
        min_size=0,
        max_size=30,
    )
)
def test_broad_phase_keeps_every_pair_the_stock_precheck_keeps(data: list[tuple[float, float, float, float]]) -> None:
    dt = 1 / 15
    vehicles = [SimpleNamespace(position=np.array([x, y]), speed=v, diagonal=d) for x, y, v, d in data]
    kept = set(candidate_pairs(vehicles, dt))
    for i, a in enumerate(vehicles):
        for j in range(i + 1, len(vehicles)):
            b = vehicles[j]
            if not np.linalg.norm(b.position - a.position) > (a.diagonal + b.diagonal) / 2 + a.speed * dt:
                assert (i, j) in kept
    assert list(candidate_pairs(vehicles, dt)) == sorted(kept)


def test_cached_lane_answers_like_the_stock_lane() -> None:
    network = RoadNetwork.straight_road_network(4, speed_limit=30)
    stock = network.get_lane(("0", "1", 2))
    cached = CachedStraightLane.from_lane(stock)
    rng = np.random.default_rng(0)
    for position in rng.uniform(-50, 500, size=(200, 2)):
        assert cached.local_coordinates(position) == stock.local_coordinates(position)
        assert cached.local_coordinates(position) == stock.local_coordinates(position)  # from the memo
    assert cached.local_coordinates([3.0, 4.0]) == stock.local_coordinates(np.array([3.0, 4.0]))
    assert len(cached.coordinates_cache) == 200


def test_cached_lane_matches_stock_on_zero_differences_and_tilted_lanes() -> None:
    network = RoadNetwork.straight_road_network(2, speed_limit=30)
    tilted = RoadNetwork.straight_road_network(2, angle=0.3, speed_limit=30).get_lane(("0", "1", 1))
    for stock in (network.get_lane(("0", "1", 1)), tilted):
        cached = CachedStraightLane.from_lane(stock)
        for position in ([0.0, 4.0], [0.0, 7.5], [12.5, 4.0], [-0.0, 4.0], [1e300, -3.0], [-1e-300, 4.0]):
            position = np.array(position)
            expected = stock.local_coordinates(position)
            got = cached.local_coordinates(position)
            assert np.array_equal(got, expected, equal_nan=True)
            assert [np.signbit(v) for v in got] == [np.signbit(v) for v in expected]
            for margin in (0, 1):
                assert cached.on_lane(position, *got, margin=margin) == stock.on_lane(
                    position, *expected, margin=margin
                )


@settings(max_examples=80, deadline=None)
@given(
    x=st.floats(-20, 600),
    y=st.one_of(st.floats(-6, 18), st.sampled_from([2.0, 6.0, 10.0, 0.0, -2.0])),
    heading=st.one_of(st.floats(-4, 4), st.just(0.0)),
)
def test_closest_lane_search_equals_stock(x: float, y: float, heading: float) -> None:
    stock = RoadNetwork.straight_road_network(4, speed_limit=30)
    fast = FastRoad(network=RoadNetwork.straight_road_network(4, speed_limit=30)).network
    position = np.array([x, y])
    assert fast.get_closest_lane_index(position, heading) == stock.get_closest_lane_index(position, heading)
    assert fast.get_closest_lane_index(position) == stock.get_closest_lane_index(position)
