"""How a simulated participant answers a query: a Boltzmann choice by its own task over the options' outcomes.

A query shows two options and, for each, where its one-second preview leaves the car (``outcome``: lane,
speed, crashed; docs/server.md). The bot scores an outcome with the reward parts of
``backend/envs/highway.py`` that the outcome determines, under its task omega
(:func:`backend.envs.highway.task_reward`, unnormalised):

    U = -1 * crashed + lane_weight * (1 - |lane - preferred_lane| / 3)
        + speed_weight * max(0, 1 - |speed - desired_speed| / speed_tolerance)

(the speed is the car's speed at the clip's end, taken as its forward speed: the heading is near zero
there). The parts the outcome does not determine count zero for both options: following distance (gap taken
as infinite), lane-change and acceleration-change penalties. A :class:`analysis.teacher.Teacher` then
answers over the two utilities: Boltzmann by Eq. 1, ``P(left) = 1 / (1 + exp(-beta (U_left - U_right)))``,
with whatever imperfections it has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from backend.envs.highway import RewardFeatures, task_reward
from backend.envs.tasks import DrivingTask

Side = Literal["left", "right"]


@dataclass(frozen=True)
class Outcome:
    """Where an option's preview leaves the car (the ``outcome`` of a query option)."""

    lane: int
    speed_m_s: float
    crashed: bool

    @classmethod
    def from_message(cls, value: dict) -> Outcome:
        return cls(lane=int(value["lane"]), speed_m_s=float(value["speed_m_s"]), crashed=bool(value["crashed"]))


def outcome_utility(outcome: Outcome, task: DrivingTask) -> float:
    """The reward parts the outcome determines, weighted by ``task`` (module docstring)."""
    features = RewardFeatures(
        collision=float(outcome.crashed),
        lane=outcome.lane,
        forward_speed=outcome.speed_m_s,
        gap=math.inf,
        lane_change=0.0,
        acceleration_change=0.0,
        on_road=1.0,
    )
    return task_reward(features, task, normalize=False)
