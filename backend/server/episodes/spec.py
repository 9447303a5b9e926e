"""What a worker needs to run (or rebuild) one episode, and what it sends back: plain picklable records."""

from __future__ import annotations

from dataclasses import dataclass, field

STEP_FRAMES = 15
"""Simulation sub-steps (and live frames) per decision step: 15 Hz simulation, 1 Hz decisions (paper, Sec. IV-A)."""


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines an episode, all of it stored in the database.

    :param seed: the scenario seed (traffic), the episode row's ``seed``.
    :param stream_key: mixed into the decision and on-screen-order randomness (the episode's row id), so two
        participants on the same scenario do not share coin flips, while a replay of one episode does.
    :param initial_belief: the posterior the block's earlier episodes ended with (None: uniform prior).
    """

    seed: int
    stream_key: int
    duration_s: float
    method: str
    parameter: float
    beta: float
    repeat_rule: str
    hypotheses_seed: int
    hypotheses_count: int
    initial_belief: tuple[float, ...] | None = None
    fast_road: bool = True
    render: bool = True
    safety_steps: int = 0
    """The protocol's ``episodes.safety_filter_steps`` (:mod:`backend.envs.safety`; 0: off)."""


@dataclass(frozen=True)
class StoredDecision:
    """One stored decision, as replay needs it: what was decided and, for a query, what became of it."""

    step: int
    sub: int
    kind: str
    action: int | None
    pair: tuple[int, int] | None = None
    chosen_action: int | None = None
    timed_out: bool = False


@dataclass(frozen=True)
class EgoState:
    """The ego car at one instant, as the browser shows it (speed) and a participant judges it (lane)."""

    speed_m_s: float
    lane: int
    """Lane index, 0 = leftmost."""


@dataclass(frozen=True)
class OptionOutcome:
    """Where one query option's preview rollout (one simulated second) leaves the ego car: the clip's last frame."""

    lane: int
    speed_m_s: float
    crashed: bool


@dataclass(frozen=True)
class DecisionOut:
    """A decision made by the worker's agent, with what the database and the browser need."""

    step: int
    sub: int
    t_s: float
    kind: str
    action: int
    pair: tuple[int, int] | None
    value: float
    scores: list
    belief_before: list[float]
    ego: EgoState
    """The ego car where the decision is taken (the state its action or question starts from)."""
    left_action: int | None = None
    right_action: int | None = None
    belief_after: dict[int, list[float]] = field(default_factory=dict)
    """For a query: the posterior after each possible answer, keyed by the chosen action (so the runner can
    commit an answer without a round trip to the worker)."""
    previews: dict[int, list[bytes]] = field(default_factory=dict)
    """For a query: the encoded preview clip of each option, keyed by action."""
    outcomes: dict[int, OptionOutcome] = field(default_factory=dict)
    """For a query: where each option's preview rollout ends, keyed by action (also without rendering)."""

    @property
    def query_pair(self) -> tuple[int, int]:
        """The two actions asked; a decision that acts has none (ValueError)."""
        if self.pair is None:
            raise ValueError(f"decision {self.step}.{self.sub} acts and asks no pair")
        return self.pair


@dataclass(frozen=True)
class FrameRow:
    """The ego car after one sub-step (a row of ``ego_frames``)."""

    frame_index: int
    t_s: float
    x_m: float
    y_m: float
    vx_m_s: float
    vy_m_s: float
    heading_rad: float
    speed_m_s: float
    lane_index: int
    action: int | None
    crashed: bool
    on_road: bool


@dataclass(frozen=True)
class FeatureRow:
    """What the reward read at the end of one executed step (a row of ``step_features``).

    The fields of ``backend.envs.highway.RewardFeatures`` with units in their names; ``gap_m`` is None where
    the env reports an infinite gap (no car ahead).
    """

    step_index: int
    collision: float
    lane: int
    forward_speed_m_s: float
    gap_m: float | None
    lane_change: float
    acceleration_change: float
    on_road: float


@dataclass(frozen=True)
class StepOut:
    """One executed decision step: its live frames, the ego rows, its reward features, whether the episode ended."""

    step: int
    action: int
    frames: list[bytes]
    rows: list[FrameRow]
    ended: str | None
    """None while running, else ``time_up`` or ``crashed``."""
    features: FeatureRow
    """What the step's reward read (the env's ``info["features"]``)."""


@dataclass(frozen=True)
class ResumeOut:
    """Where a rebuilt episode stands: the rows of every replayed step, the current picture and position."""

    step: int
    sub: int
    t_s: float
    rows: list[FrameRow]
    still: bytes | None
    ended: str | None
    frame_size: tuple[int, int]
    ego: EgoState
    features: list[FeatureRow]
    """The reward features of every replayed step."""
