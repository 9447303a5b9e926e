"""Who a simulated participant is: the pre-survey answers it gives, and the task it then answers queries by.

The paper's subjects stated a preferred lane, a preferred speed in [20, 30] m/s, whether lane or speed
matters more, and their gender, and were told to answer consistently with those preferences (Sec. IV-B).
A bot draws the same four answers from its own seeded generator; its task omega is the study's rule for
stated preferences, :func:`backend.envs.tasks.task_from_preferences`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from backend.envs.tasks import (
    DEFAULT_PRIOR,
    LANES_COUNT,
    DrivingTask,
    StatedPreferences,
    TaskPrior,
    task_from_preferences,
)

SPEED_RANGE_M_S = (20.0, 30.0)
GENDERS = ("female", "male", "non_binary", "undisclosed")


@dataclass(frozen=True)
class Persona:
    """A bot's stated preferences (what it answers in the pre-survey) and the task they stand for."""

    preferred_lane: int
    """0 = leftmost."""
    preferred_speed_m_s: float
    """Rounded to 0.1 m/s, as it is typed into the survey."""
    priority: Literal["lane", "speed"]
    gender: str

    @property
    def task(self) -> DrivingTask:
        """The stated-preference task under the shipped network's prior (the server's, when it runs that one)."""
        return self.task_under(DEFAULT_PRIOR)

    def task_under(self, prior: TaskPrior) -> DrivingTask:
        """The stated-preference task under ``prior``."""
        preferences = StatedPreferences(
            preferred_lane=self.preferred_lane, preferred_speed=self.preferred_speed_m_s, priority=self.priority
        )
        return task_from_preferences(preferences, prior)


def draw_persona(rng: np.random.Generator, genders: tuple[str, ...] = GENDERS) -> Persona:
    """Uniform lane, speed uniform on [20, 30] m/s, priority lane or speed with equal chance, uniform gender."""
    return Persona(
        preferred_lane=int(rng.integers(LANES_COUNT)),
        preferred_speed_m_s=round(float(rng.uniform(*SPEED_RANGE_M_S)), 1),
        priority="lane" if rng.random() < 0.5 else "speed",
        gender=str(rng.choice(genders)),
    )
