"""The driving task space omega, its prior, its vector encoding and the map from stated preferences.

A task says what a driver wants (paper, Sec. IV-A: "preferences over the desired lane and lane changes, speed
range, acceleration, and following distance"). The reward of :mod:`backend.envs.highway` is a weighted sum of
named parts whose weights and targets come from the task:

=====================  ==========================================  ===============  ===============  ==========
field                  meaning                                     prior v1         prior v2         unit
=====================  ==========================================  ===============  ===============  ==========
preferred_lane         lane the driver wants (0 leftmost, 3 right)  uniform {0..3}   uniform {0..3}   lane index
lane_weight            reward in the preferred lane, falling        U[0, 0.3]        U[0, 1]          reward
                       linearly to 0 three lanes away
desired_speed          speed at which the speed reward peaks        U[20, 30]        U[20, 30]        m/s
speed_tolerance        speed reward falls linearly to 0 at          U[4, 10]         U[4, 10]         m/s
                       desired_speed ± speed_tolerance
speed_weight           peak speed reward                            U[0.1, 0.5]      U[0.1, 1]        reward
lane_change_penalty    cost of each lane change begun               U[0, 0.2]        U[0, 0.2]        reward
accel_change_penalty   cost of each change of longitudinal command  U[0, 0.2]        U[0, 0.2]        reward
following_distance     gap below which close following is           U[15, 45]        U[15, 45]        m
                       penalised, linearly down to -1 at zero gap
=====================  ==========================================  ===============  ===============  ==========

Why these ranges (the paper did not publish its own): the original prototype used a per-lane reward rising to
0.1, a speed reward of 0.4 over [20, 30] m/s, penalties of 0.1 and a minimum following distance of 0.15
normalised observation units (30 m, the x range of the Kinematics observation being ±200 m). Prior ``v1``
contains the prototype's value near the middle of each range. Collision (-1) and the close-following scale
(-1) are fixed: they set the reward's unit.

Prior ``v2`` widens the two preference weights (lane up to 1, speed up to 1), and nothing else, for a measured
reason: the network trained on ``v1`` is only weakly task-specific (a policy gains 0.53 reward per 40 s drive
on its own task over the other tasks' policies, lane adherence 0.29, near the 0.25 of ignoring the lane;
``analysis/results/driving/README.md``). Under ``v1`` a lane off costs at most 0.1 reward per step before
normalisation, small against close following (up to -1), so traffic, not the task, decides what the car does.
``v2`` contains ``v1``, so every ``v1`` task is a ``v2`` task.

A prior is a :class:`TaskPrior`: its ranges define both the sampling and the encoding, so a network must be
used with the prior it was trained on. The model's manifest names it (``env_config.task_prior``);
:data:`DEFAULT_PRIOR` is the shipped model's (a test checks that they agree).

A task outside the bounds of every prior is rejected (:class:`~backend.envs.errors.TaskError`), and so is the
encoding of a task outside the prior it is encoded with. The encoding (:meth:`TaskPrior.encode`) is a fixed
11-vector for conditioning networks: a one-hot of the preferred lane, then every other field mapped linearly
from its prior range onto [0, 1], in the order of the table. :func:`task_from_preferences` turns a
participant's pre-survey answers into a task (see its docstring).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from backend.envs.errors import TaskError

LANES_COUNT = 4
"""Lanes of the paper's highway; lane 0 is the leftmost (highway-env's LANE_LEFT lowers the index)."""

#: prior range [low, high] of every continuous task field under prior v1, in the order of the encoding
V1_RANGES: dict[str, tuple[float, float]] = {
    "lane_weight": (0.0, 0.3),
    "desired_speed": (20.0, 30.0),
    "speed_tolerance": (4.0, 10.0),
    "speed_weight": (0.1, 0.5),
    "lane_change_penalty": (0.0, 0.2),
    "accel_change_penalty": (0.0, 0.2),
    "following_distance": (15.0, 45.0),
}

#: prior v2: v1 with wider preference weights (module docstring)
V2_RANGES: dict[str, tuple[float, float]] = {**V1_RANGES, "lane_weight": (0.0, 1.0), "speed_weight": (0.1, 1.0)}

ENCODING_SIZE = LANES_COUNT + len(V1_RANGES)
"""Length of a task encoding: lane one-hot, then one entry per continuous field."""


class DrivingTask(BaseModel):
    """One task omega: what the driver wants, with units (see the module table for meanings and priors).

    Every field is bounded by the widest prior's range (``v2``, which contains ``v1``): no Q-network trained on
    a prior knows other tasks. The bounds in the ``Field`` declarations repeat :data:`V2_RANGES` (a test
    checks they agree); :meth:`TaskPrior.encode` checks a task against the narrower prior it encodes with.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    preferred_lane: int = Field(ge=0, le=LANES_COUNT - 1, description="lane index, 0 = leftmost")
    lane_weight: float = Field(ge=0.0, le=1.0, description="reward in the preferred lane [reward]")
    desired_speed: float = Field(ge=20.0, le=30.0, description="[m/s]")
    speed_tolerance: float = Field(ge=4.0, le=10.0, description="half width of the speed reward [m/s]")
    speed_weight: float = Field(ge=0.1, le=1.0, description="peak speed reward [reward]")
    lane_change_penalty: float = Field(ge=0.0, le=0.2, description="cost per lane change begun [reward]")
    accel_change_penalty: float = Field(ge=0.0, le=0.2, description="cost per change of longitudinal command")
    following_distance: float = Field(ge=15.0, le=45.0, description="minimum comfortable gap [m]")

    def encode(self, prior: TaskPrior | None = None) -> np.ndarray:
        """The float32 vector of length :data:`ENCODING_SIZE` that conditions networks on this task, under
        ``prior`` (default :data:`DEFAULT_PRIOR`)."""
        return (prior or DEFAULT_PRIOR).encode(self)

    @classmethod
    def decode(cls, vector: np.ndarray, prior: TaskPrior | None = None) -> DrivingTask:
        """Inverse of :meth:`encode` (up to float32 rounding of the continuous fields)."""
        return (prior or DEFAULT_PRIOR).decode(vector)


class TaskPrior(BaseModel):
    """A named task prior: the preferred lane uniform over the lanes, every other field uniform on its range.

    The ranges are also the encoding's coordinates, so a network is tied to the prior it was trained on.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    ranges: dict[str, tuple[float, float]]

    @model_validator(mode="after")
    def _check_ranges(self) -> TaskPrior:
        if list(self.ranges) != list(V1_RANGES):
            raise ValueError(f"a prior has a range for each of {list(V1_RANGES)}, in that order")
        for name, (low, high) in self.ranges.items():
            bound_low, bound_high = V2_RANGES[name]
            if not bound_low <= low < high <= bound_high:
                raise ValueError(f"{name} range [{low}, {high}] is empty or outside [{bound_low}, {bound_high}]")
        return self

    def contains(self, task: DrivingTask) -> bool:
        """Whether ``task`` lies in this prior's support."""
        return all(low <= getattr(task, name) <= high for name, (low, high) in self.ranges.items())

    def sample(self, rng: np.random.Generator) -> DrivingTask:
        """One task drawn from this prior."""
        lane = int(rng.integers(LANES_COUNT))
        fields = {name: float(rng.uniform(low, high)) for name, (low, high) in self.ranges.items()}
        return DrivingTask(preferred_lane=lane, **fields)

    def encode(self, task: DrivingTask) -> np.ndarray:
        """The encoding of ``task``, inside [0, 1]; a task outside this prior raises :class:`TaskError`."""
        if not self.contains(task):
            raise TaskError(f"the task lies outside task prior {self.name!r}: {task}")
        vector = np.zeros(ENCODING_SIZE, dtype=np.float32)
        vector[task.preferred_lane] = 1.0
        for k, (name, (low, high)) in enumerate(self.ranges.items()):
            vector[LANES_COUNT + k] = (getattr(task, name) - low) / (high - low)
        return vector

    def decode(self, vector: np.ndarray) -> DrivingTask:
        """Inverse of :meth:`encode` (up to float32 rounding of the continuous fields)."""
        vector = np.asarray(vector, dtype=np.float64)
        if vector.shape != (ENCODING_SIZE,):
            raise TaskError(f"a task encoding has shape ({ENCODING_SIZE},), got {vector.shape}")
        fields = {
            name: low + float(vector[LANES_COUNT + k]) * (high - low)
            for k, (name, (low, high)) in enumerate(self.ranges.items())
        }
        return make_task(preferred_lane=int(np.argmax(vector[:LANES_COUNT])), **fields)

    def midpoint(self, name: str) -> float:
        """The middle of a field's range."""
        low, high = self.ranges[name]
        return (low + high) / 2


#: every prior by name; a model's manifest names the one its network was trained on
PRIORS: dict[str, TaskPrior] = {
    "v1": TaskPrior(name="v1", ranges=V1_RANGES),
    "v2": TaskPrior(name="v2", ranges=V2_RANGES),
}

DEFAULT_PRIOR = PRIORS["v2"]
"""The prior of the shipped driving model (``models/pretrained/driving``; a test checks its manifest)."""


def task_prior(name: str) -> TaskPrior:
    """The prior called ``name``; an unknown name raises :class:`TaskError`."""
    try:
        return PRIORS[name]
    except KeyError:
        raise TaskError(f"unknown task prior {name!r}; known: {', '.join(PRIORS)}") from None


def make_task(**fields: float) -> DrivingTask:
    """Build a task, raising :class:`TaskError` (not pydantic's error) on out-of-range fields."""
    try:
        return DrivingTask(**fields)
    except ValidationError as error:
        raise TaskError(str(error)) from error


def sample_task(rng: np.random.Generator, prior: TaskPrior | None = None) -> DrivingTask:
    """One task drawn from ``prior`` (default :data:`DEFAULT_PRIOR`)."""
    return (prior or DEFAULT_PRIOR).sample(rng)


def sample_tasks(rng: np.random.Generator, n: int, prior: TaskPrior | None = None) -> list[DrivingTask]:
    """``n`` independent tasks from ``prior`` (default :data:`DEFAULT_PRIOR`), e.g. the hypotheses of a Q-library."""
    if n < 0:
        raise TaskError("the number of tasks must be non-negative")
    return [sample_task(rng, prior) for _ in range(n)]


def encode_tasks(tasks: list[DrivingTask], prior: TaskPrior | None = None) -> np.ndarray:
    """The encodings of several tasks under ``prior`` as one float32 array of shape (N, :data:`ENCODING_SIZE`)."""
    if not tasks:
        return np.zeros((0, ENCODING_SIZE), dtype=np.float32)
    return np.stack([task.encode(prior) for task in tasks])


class StatedPreferences(BaseModel):
    """A participant's pre-survey answers (paper, Sec. IV-B)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    preferred_lane: int = Field(ge=0, le=LANES_COUNT - 1, description="lane index, 0 = leftmost")
    preferred_speed: float = Field(ge=20.0, le=30.0, description="[m/s], the study asks within 20-30")
    priority: Literal["lane", "speed"] = Field(description="which preference matters more to them")


def priority_weights(priority: Literal["lane", "speed"], prior: TaskPrior | None = None) -> tuple[float, float]:
    """(lane_weight, speed_weight) for a stated priority: the prioritised term at the top of its prior range,
    the other a quarter of the way up its own, so the stated priority wins whenever the two conflict (under
    ``v1``: lane (0.3, 0.2), speed (0.075, 0.5))."""
    ranges = (prior or DEFAULT_PRIOR).ranges
    (lane_low, lane_high), (speed_low, speed_high) = ranges["lane_weight"], ranges["speed_weight"]
    if priority == "lane":
        return lane_high, speed_low + 0.25 * (speed_high - speed_low)
    return lane_low + 0.25 * (lane_high - lane_low), speed_high


def task_from_preferences(preferences: StatedPreferences, prior: TaskPrior | None = None) -> DrivingTask:
    """The task a participant's stated preferences stand for, under ``prior`` (default :data:`DEFAULT_PRIOR`).

    The rule: preferred lane and desired speed are taken as stated; the weights of lane and speed follow the
    stated priority (:func:`priority_weights`: under ``v1`` lane priority gives lane 0.3 / speed 0.2, speed
    priority gives lane 0.075 / speed 0.5); the fields the survey does not ask about (speed tolerance,
    penalties, following distance) sit at the middle of their prior ranges. This is the task a simulated
    participant answers with and the one the study's return under stated preferences is measured against.
    """
    prior = prior or DEFAULT_PRIOR
    lane_weight, speed_weight = priority_weights(preferences.priority, prior)
    return DrivingTask(
        preferred_lane=preferences.preferred_lane,
        lane_weight=lane_weight,
        desired_speed=preferences.preferred_speed,
        speed_tolerance=prior.midpoint("speed_tolerance"),
        speed_weight=speed_weight,
        lane_change_penalty=prior.midpoint("lane_change_penalty"),
        accel_change_penalty=prior.midpoint("accel_change_penalty"),
        following_distance=prior.midpoint("following_distance"),
    )


def default_task() -> DrivingTask:
    """The prototype's task: rightmost lane, 0.1 lane reward, 0.4 speed reward peaking at 25 m/s over [20, 30]."""
    return DrivingTask(
        preferred_lane=LANES_COUNT - 1,
        lane_weight=0.1,
        desired_speed=25.0,
        speed_tolerance=5.0,
        speed_weight=0.4,
        lane_change_penalty=0.1,
        accel_change_penalty=0.1,
        following_distance=30.0,
    )
