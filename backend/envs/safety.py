"""A safety filter on the driving robot's executed action, the same for every querying method.

Why: the robot acts on the posterior mean of the Q-library, and the more it learns, the more it drives like a
single task-specific policy of the network, whose lane changes crash in 7-10% of drives (the driving README's
crash section). Never asking averages many policies and crashes far less, so without a filter learning the task
costs safety, and a comparison of querying methods measures the network's flaws as much as the questions.

How: before executing the action of highest posterior-expected Q, the filter rolls it out in the simulator for
``steps`` policy steps (the action, then IDLE: keep lane and speed) and, if the car crashes, takes the next action
by expected Q that does not. When every action crashes within the horizon, it takes the one whose crash comes
last (ties by expected Q). The rollout is exact and leaves the env untouched
(:meth:`~backend.envs.highway.InterjectHighwayEnv.crash_step`), so a filtered drive replays bit for bit. It
looks ahead with the simulator's own future, an optimistic model of the traffic that every method gets alike; it
never changes which questions are asked or what the robot learns, only which action is executed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backend.envs.highway import InterjectHighwayEnv

#: policy steps the paper protocol's filter looks ahead: one step missed crashes that a lane change begun now
#: causes in the next second (measured on the known-task robot: driving README, crash section)
DEFAULT_SAFETY_STEPS = 2


@dataclass(frozen=True)
class SafeChoice:
    """The executed action and what the filter did to the robot's proposal."""

    action: int
    proposed: int
    crash_step: int | None
    """The policy step in which the executed action still crashes within the horizon (None: it does not)."""

    @property
    def overridden(self) -> bool:
        """True when the filter replaced the robot's proposed action."""
        return self.action != self.proposed


@dataclass(frozen=True)
class SafetyFilter:
    """Execute the best action by expected Q that does not crash within ``steps`` policy steps (module docstring)."""

    steps: int = DEFAULT_SAFETY_STEPS

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"a safety filter looks at least one policy step ahead, got {self.steps}")

    def choose(self, env: InterjectHighwayEnv, expected_q: np.ndarray) -> SafeChoice:
        """The action to execute at ``env``'s current state, given the robot's expected Q of every action."""
        order = [int(a) for a in np.argsort(-np.asarray(expected_q, dtype=float), kind="stable")]
        latest: tuple[int, int] | None = None  # (crash step, action) of the least bad crashing action
        for action in order:
            step = env.crash_step(action, self.steps)
            if step is None:
                return SafeChoice(action, order[0], None)
            if latest is None or step > latest[0]:
                latest = (step, action)
        assert latest is not None  # the env has at least one action
        return SafeChoice(latest[1], order[0], latest[0])


def safety_filter(steps: int) -> SafetyFilter | None:
    """The filter a setting of ``steps`` asks for: None for 0 (the robot executes its own choice)."""
    if steps < 0:
        raise ValueError(f"safety filter steps must be 0 (off) or more, got {steps}")
    return SafetyFilter(steps) if steps else None
