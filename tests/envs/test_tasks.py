"""The task space: prior, encoding, and the stated-preferences rule."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from backend.envs.errors import TaskError
from backend.envs.tasks import (
    DEFAULT_PRIOR,
    ENCODING_SIZE,
    LANES_COUNT,
    PRIORS,
    V1_RANGES,
    V2_RANGES,
    DrivingTask,
    StatedPreferences,
    TaskPrior,
    default_task,
    encode_tasks,
    make_task,
    priority_weights,
    sample_task,
    sample_tasks,
    task_from_preferences,
    task_prior,
)

PRIOR_RANGES = V2_RANGES  # the default prior's (DEFAULT_PRIOR is v2 while the shipped model is)


def test_field_bounds_repeat_the_widest_prior_ranges() -> None:
    for name, (low, high) in V2_RANGES.items():
        metadata = {type(m).__name__: m for m in DrivingTask.model_fields[name].metadata}
        assert metadata["Ge"].ge == low
        assert metadata["Le"].le == high


def test_prior_samples_lie_in_their_ranges_and_cover_every_lane(rng: np.random.Generator) -> None:
    tasks = sample_tasks(rng, 400)
    assert {task.preferred_lane for task in tasks} == set(range(LANES_COUNT))
    for name, (low, high) in PRIOR_RANGES.items():
        values = np.array([getattr(task, name) for task in tasks])
        assert values.min() >= low and values.max() <= high
        # uniform on the range: the mean is near the middle (SE of 400 uniform draws is 0.0144 of the width)
        assert abs(values.mean() - (low + high) / 2) < 0.06 * (high - low)


def test_sampling_is_reproducible_from_the_generator() -> None:
    first = sample_tasks(np.random.default_rng(5), 3)
    second = sample_tasks(np.random.default_rng(5), 3)
    assert first == second
    assert sample_task(np.random.default_rng(6)) != first[0]


def test_encoding_layout() -> None:
    task = make_task(
        preferred_lane=2,
        lane_weight=0.15,
        desired_speed=20.0,
        speed_tolerance=10.0,
        speed_weight=0.3,
        lane_change_penalty=0.05,
        accel_change_penalty=0.2,
        following_distance=30.0,
    )
    expected_v1 = [0, 0, 1, 0, 0.5, 0.0, 1.0, 0.5, 0.25, 1.0, 0.5]
    np.testing.assert_allclose(task.encode(PRIORS["v1"]), expected_v1, atol=1e-7)
    expected_v2 = [0, 0, 1, 0, 0.15, 0.0, 1.0, 0.2 / 0.9, 0.25, 1.0, 0.5]
    np.testing.assert_allclose(task.encode(), expected_v2, atol=1e-7)  # the default prior, v2
    assert task.encode().dtype == np.float32
    assert encode_tasks([task, default_task()]).shape == (2, ENCODING_SIZE)
    assert encode_tasks([]).shape == (0, ENCODING_SIZE)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_encoding_round_trips_and_stays_in_the_unit_box(seed: int) -> None:
    task = sample_task(np.random.default_rng(seed))
    vector = task.encode()
    assert vector.shape == (ENCODING_SIZE,)
    assert vector.min() >= 0.0 and vector.max() <= 1.0
    decoded = DrivingTask.decode(vector)
    assert decoded.preferred_lane == task.preferred_lane
    for name, (low, high) in PRIOR_RANGES.items():
        assert getattr(decoded, name) == pytest.approx(getattr(task, name), abs=1e-6 * (high - low))


def test_out_of_range_tasks_and_encodings_are_rejected() -> None:
    fields = default_task().model_dump()
    with pytest.raises(TaskError):
        make_task(**{**fields, "desired_speed": 35.0})
    with pytest.raises(TaskError):
        make_task(**{**fields, "preferred_lane": 4})
    with pytest.raises(TaskError):
        DrivingTask.decode(np.zeros(3))
    with pytest.raises(TaskError):
        sample_tasks(np.random.default_rng(0), -1)


@pytest.mark.parametrize(
    ("prior", "priority", "lane_weight", "speed_weight"),
    [("v1", "lane", 0.3, 0.2), ("v1", "speed", 0.075, 0.5), ("v2", "lane", 1.0, 0.325), ("v2", "speed", 0.25, 1.0)],
)
def test_stated_preferences_map_by_the_documented_rule(
    prior: str, priority: str, lane_weight: float, speed_weight: float
) -> None:
    stated = StatedPreferences(preferred_lane=1, preferred_speed=27.5, priority=priority)
    task = task_from_preferences(stated, PRIORS[prior])
    if prior == DEFAULT_PRIOR.name:
        assert task_from_preferences(stated) == task
    assert task == DrivingTask(
        preferred_lane=1,
        lane_weight=lane_weight,
        desired_speed=27.5,
        speed_tolerance=7.0,
        speed_weight=speed_weight,
        lane_change_penalty=0.1,
        accel_change_penalty=0.1,
        following_distance=30.0,
    )


@pytest.mark.parametrize("prior", ["v1", "v2"])
def test_stated_priority_decides_which_term_dominates(prior: str) -> None:
    lane_first, speed_first = (
        task_from_preferences(StatedPreferences(preferred_lane=0, preferred_speed=20, priority=p), PRIORS[prior])
        for p in ("lane", "speed")
    )
    assert lane_first.lane_weight > lane_first.speed_weight * 1.4
    assert speed_first.speed_weight > speed_first.lane_weight * 3.5
    assert lane_first.lane_weight > speed_first.lane_weight
    assert speed_first.speed_weight > lane_first.speed_weight


@pytest.mark.parametrize(
    "answers",
    [
        {"preferred_lane": 0, "preferred_speed": 19.9, "priority": "lane"},
        {"preferred_lane": 4, "preferred_speed": 25, "priority": "lane"},
        {"preferred_lane": 0, "preferred_speed": 25, "priority": "comfort"},
    ],
)
def test_stated_preferences_outside_the_survey_are_rejected(answers: dict) -> None:
    with pytest.raises(ValidationError):
        StatedPreferences(**answers)


def test_prior_v2_widens_only_the_preference_weights_and_contains_v1() -> None:
    changed = {name for name in V1_RANGES if V1_RANGES[name] != V2_RANGES[name]}
    assert changed == {"lane_weight", "speed_weight"}
    for name, (low, high) in V1_RANGES.items():
        assert V2_RANGES[name][0] <= low < high <= V2_RANGES[name][1]
    v1_tasks = sample_tasks(np.random.default_rng(3), 50, PRIORS["v1"])
    assert all(PRIORS["v2"].contains(task) for task in v1_tasks)


@pytest.mark.parametrize("name", list(PRIORS))
def test_each_prior_samples_within_and_round_trips_its_encoding(name: str) -> None:
    prior = task_prior(name)
    tasks = sample_tasks(np.random.default_rng(11), 300, prior)
    for field_name, (low, high) in prior.ranges.items():
        values = np.array([getattr(task, field_name) for task in tasks])
        assert values.min() >= low and values.max() <= high
        assert abs(values.mean() - prior.midpoint(field_name)) < 0.07 * (high - low)
    encoded = encode_tasks(tasks, prior)
    assert encoded.min() >= 0.0 and encoded.max() <= 1.0
    decoded = prior.decode(encoded[0])
    for field_name, (low, high) in prior.ranges.items():
        assert getattr(decoded, field_name) == pytest.approx(getattr(tasks[0], field_name), abs=1e-6 * (high - low))


def test_the_same_task_encodes_differently_under_each_prior() -> None:
    task = default_task()  # lane weight 0.1, speed weight 0.4
    v1, v2 = task.encode(PRIORS["v1"]), task.encode(PRIORS["v2"])
    assert v1[4] == pytest.approx(0.1 / 0.3) and v2[4] == pytest.approx(0.1)
    assert v1[7] == pytest.approx(0.3 / 0.4) and v2[7] == pytest.approx(0.3 / 0.9)
    np.testing.assert_array_equal(np.delete(v1, [4, 7]), np.delete(v2, [4, 7]))
    assert task.encode() == pytest.approx(v2)  # the default prior is v2


def test_a_task_outside_the_prior_it_is_encoded_with_is_refused() -> None:
    strong = make_task(**{**default_task().model_dump(), "lane_weight": 0.9})
    assert PRIORS["v2"].contains(strong) and not PRIORS["v1"].contains(strong)
    with pytest.raises(TaskError, match="outside task prior 'v1'"):
        strong.encode(PRIORS["v1"])
    with pytest.raises(TaskError):
        make_task(**{**default_task().model_dump(), "lane_weight": 1.1})  # outside every prior


def test_unknown_and_malformed_priors_are_refused() -> None:
    with pytest.raises(TaskError, match="unknown task prior"):
        task_prior("v9")
    with pytest.raises(ValidationError):
        TaskPrior(name="bad", ranges={**V1_RANGES, "lane_weight": (0.0, 2.0)})
    with pytest.raises(ValidationError):
        TaskPrior(name="bad", ranges={"lane_weight": (0.0, 0.3)})
    with pytest.raises(ValidationError):
        TaskPrior(name="bad", ranges={**V1_RANGES, "speed_weight": (0.5, 0.5)})


def test_priority_weights_follow_each_prior_by_the_same_rule() -> None:
    assert priority_weights("lane", PRIORS["v1"]) == pytest.approx((0.3, 0.2))
    assert priority_weights("speed", PRIORS["v1"]) == pytest.approx((0.075, 0.5))
    assert priority_weights("lane", PRIORS["v2"]) == pytest.approx((1.0, 0.325))
    assert priority_weights("speed", PRIORS["v2"]) == pytest.approx((0.25, 1.0))
    stated = StatedPreferences(preferred_lane=2, preferred_speed=24.0, priority="lane")
    task = task_from_preferences(stated, PRIORS["v2"])
    assert (task.lane_weight, task.speed_weight) == pytest.approx((1.0, 0.325))
    assert PRIORS["v2"].contains(task)
