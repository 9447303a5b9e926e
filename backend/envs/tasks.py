"""The driving task space omega, its prior, its vector encoding and the map from stated preferences.

A task says what a driver wants (paper, Sec. IV-A: "preferences over the desired lane and lane changes, speed
range, acceleration, and following distance"). The reward of :mod:`backend.envs.highway` is a weighted sum of
named parts whose weights and targets come from the task:

=====================  ==========================================  ========================  ================
field                  meaning                                     prior                     unit
=====================  ==========================================  ========================  ================
preferred_lane         lane the driver wants (0 leftmost, 3 right)  uniform on {0, 1, 2, 3}   lane index
lane_weight            reward in the preferred lane, falling        U[0, 0.3]                 reward
                       linearly to 0 three lanes away
desired_speed          speed at which the speed reward peaks        U[20, 30]                 m/s
speed_tolerance        speed reward falls linearly to 0 at          U[4, 10]                  m/s
                       desired_speed ± speed_tolerance
speed_weight           peak speed reward                            U[0.1, 0.5]               reward
lane_change_penalty    cost of each lane change begun               U[0, 0.2]                 reward
accel_change_penalty   cost of each change of longitudinal command  U[0, 0.2]                 reward
following_distance     gap below which close following is           U[15, 45]                 m
                       penalised, linearly down to -1 at zero gap
=====================  ==========================================  ========================  ================

Why these ranges (the paper did not publish its own): the original prototype used a per-lane reward rising to
0.1, a speed reward of 0.4 over [20, 30] m/s, penalties of 0.1 and a minimum following distance of 0.15
normalised observation units (30 m, the x range of the Kinematics observation being ±200 m). Each prior range
contains the prototype's value near its middle and is wide enough that tasks disagree about the best action in
common traffic (slow down behind a slower car, or change lane to overtake: Fig. 3 of the paper). Collision (-1)
and the close-following scale (-1) are fixed: they set the reward's unit.

A task outside the prior's support is rejected (:class:`~backend.envs.errors.TaskError`). The encoding
(:meth:`DrivingTask.encode`) is a fixed 11-vector for conditioning networks: a one-hot of the
preferred lane, then every other field mapped linearly from its prior range onto [0, 1], in the order of the
table. :func:`task_from_preferences` turns a participant's pre-survey answers into a task (see its docstring).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from backend.envs.errors import TaskError

LANES_COUNT = 4
"""Lanes of the paper's highway; lane 0 is the leftmost (highway-env's LANE_LEFT lowers the index)."""

#: prior range [low, high] of every continuous task field, in the order of the encoding
PRIOR_RANGES: dict[str, tuple[float, float]] = {
    "lane_weight": (0.0, 0.3),
    "desired_speed": (20.0, 30.0),
    "speed_tolerance": (4.0, 10.0),
    "speed_weight": (0.1, 0.5),
    "lane_change_penalty": (0.0, 0.2),
    "accel_change_penalty": (0.0, 0.2),
    "following_distance": (15.0, 45.0),
}

ENCODING_SIZE = LANES_COUNT + len(PRIOR_RANGES)
"""Length of :meth:`DrivingTask.encode`: lane one-hot, then one entry per field of :data:`PRIOR_RANGES`."""


class DrivingTask(BaseModel):
    """One task omega: what the driver wants, with units (see the module table for meanings and priors).

    Every field is bounded by its prior range: no Q-network trained on the prior knows other tasks, and the
    bounds keep :meth:`encode` inside [0, 1]. The bounds in the ``Field`` declarations repeat
    :data:`PRIOR_RANGES` (a test checks they agree).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    preferred_lane: int = Field(ge=0, le=LANES_COUNT - 1, description="lane index, 0 = leftmost")
    lane_weight: float = Field(ge=0.0, le=0.3, description="reward in the preferred lane [reward]")
    desired_speed: float = Field(ge=20.0, le=30.0, description="[m/s]")
    speed_tolerance: float = Field(ge=4.0, le=10.0, description="half width of the speed reward [m/s]")
    speed_weight: float = Field(ge=0.1, le=0.5, description="peak speed reward [reward]")
    lane_change_penalty: float = Field(ge=0.0, le=0.2, description="cost per lane change begun [reward]")
    accel_change_penalty: float = Field(ge=0.0, le=0.2, description="cost per change of longitudinal command")
    following_distance: float = Field(ge=15.0, le=45.0, description="minimum comfortable gap [m]")

    def encode(self) -> np.ndarray:
        """The fixed float32 vector of length :data:`ENCODING_SIZE` that conditions networks on this task."""
        vector = np.zeros(ENCODING_SIZE, dtype=np.float32)
        vector[self.preferred_lane] = 1.0
        for k, (name, (low, high)) in enumerate(PRIOR_RANGES.items()):
            vector[LANES_COUNT + k] = (getattr(self, name) - low) / (high - low)
        return vector

    @classmethod
    def decode(cls, vector: np.ndarray) -> DrivingTask:
        """Inverse of :meth:`encode` (up to float32 rounding of the continuous fields)."""
        vector = np.asarray(vector, dtype=np.float64)
        if vector.shape != (ENCODING_SIZE,):
            raise TaskError(f"a task encoding has shape ({ENCODING_SIZE},), got {vector.shape}")
        fields = {
            name: low + float(vector[LANES_COUNT + k]) * (high - low)
            for k, (name, (low, high)) in enumerate(PRIOR_RANGES.items())
        }
        return make_task(preferred_lane=int(np.argmax(vector[:LANES_COUNT])), **fields)


def make_task(**fields: float) -> DrivingTask:
    """Build a task, raising :class:`TaskError` (not pydantic's error) on out-of-range fields."""
    try:
        return DrivingTask(**fields)
    except ValidationError as error:
        raise TaskError(str(error)) from error


def sample_task(rng: np.random.Generator) -> DrivingTask:
    """One task drawn from the documented prior (module table)."""
    lane = int(rng.integers(LANES_COUNT))
    fields = {name: float(rng.uniform(low, high)) for name, (low, high) in PRIOR_RANGES.items()}
    return DrivingTask(preferred_lane=lane, **fields)


def sample_tasks(rng: np.random.Generator, n: int) -> list[DrivingTask]:
    """``n`` independent tasks from the prior, e.g. the hypotheses of a Q-library."""
    if n < 0:
        raise TaskError("the number of tasks must be non-negative")
    return [sample_task(rng) for _ in range(n)]


def encode_tasks(tasks: list[DrivingTask]) -> np.ndarray:
    """The encodings of several tasks as one float32 array of shape (N, :data:`ENCODING_SIZE`)."""
    if not tasks:
        return np.zeros((0, ENCODING_SIZE), dtype=np.float32)
    return np.stack([task.encode() for task in tasks])


def prior_midpoint(name: str) -> float:
    """The middle of a field's prior range."""
    low, high = PRIOR_RANGES[name]
    return (low + high) / 2


class StatedPreferences(BaseModel):
    """A participant's pre-survey answers (paper, Sec. IV-B)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    preferred_lane: int = Field(ge=0, le=LANES_COUNT - 1, description="lane index, 0 = leftmost")
    preferred_speed: float = Field(ge=20.0, le=30.0, description="[m/s], the study asks within 20-30")
    priority: Literal["lane", "speed"] = Field(description="which preference matters more to them")


#: (lane_weight, speed_weight) for each stated priority: the prioritised term at the top of its prior range,
#: the other a quarter of the way up its own, so the stated priority wins whenever the two conflict.
PRIORITY_WEIGHTS: dict[str, tuple[float, float]] = {"lane": (0.3, 0.2), "speed": (0.075, 0.5)}


def task_from_preferences(preferences: StatedPreferences) -> DrivingTask:
    """The task a participant's stated preferences stand for.

    The rule: preferred lane and desired speed are taken as stated; the weights of lane and speed follow the
    stated priority (:data:`PRIORITY_WEIGHTS`: lane priority gives lane 0.3 / speed 0.2, speed priority gives
    lane 0.075 / speed 0.5); the fields the survey does not ask about (speed tolerance, penalties, following
    distance) sit at the middle of their prior ranges. This is the task a simulated participant answers with
    and the one the study's adherence metrics are measured against.
    """
    lane_weight, speed_weight = PRIORITY_WEIGHTS[preferences.priority]
    return DrivingTask(
        preferred_lane=preferences.preferred_lane,
        lane_weight=lane_weight,
        desired_speed=preferences.preferred_speed,
        speed_tolerance=prior_midpoint("speed_tolerance"),
        speed_weight=speed_weight,
        lane_change_penalty=prior_midpoint("lane_change_penalty"),
        accel_change_penalty=prior_midpoint("accel_change_penalty"),
        following_distance=prior_midpoint("following_distance"),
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
