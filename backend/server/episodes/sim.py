"""One study episode inside a worker process: the driving env, the online agent and their randomness.

An :class:`EpisodeSim` is a pure function of its :class:`~backend.server.episodes.spec.EpisodeSpec` and the
answers it is given. Its randomness comes from generators seeded by (scenario seed, stream key, step,
sub-decision), never from a running stream, so :meth:`EpisodeSim.replay` of the stored decisions rebuilds
the env *and* the agent exactly (traffic, belief, the pairs already asked at the current state), and checks
every recomputed decision against the stored one.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable

import numpy as np

from backend.agent import OnlineAgent
from backend.envs.frames import FrameEncoder
from backend.envs.highway import InterjectHighwayEnv, RewardFeatures
from backend.envs.safety import safety_filter
from backend.envs.tasks import DEFAULT_PRIOR, TaskPrior, default_task, encode_tasks, sample_tasks
from backend.querying import Decision, RepeatRule, make_discrete_strategy
from backend.server.episodes.spec import (
    STEP_FRAMES,
    DecisionOut,
    EgoState,
    EpisodeSpec,
    FeatureRow,
    FrameRow,
    OptionOutcome,
    ResumeOut,
    StepOut,
    StoredDecision,
)
from models.mlp import BoundLibrary, TaskConditionedMLP

_DECISION_STREAM = 0
_SIDE_STREAM = 1


class ReplayMismatchError(RuntimeError):
    """A stored decision differs from the one the replay recomputes (another model, or corrupted data)."""


def feature_row(step_index: int, features: RewardFeatures) -> FeatureRow:
    """The ``step_features`` row of a step's reward features (an infinite gap, no car ahead, becomes None)."""
    return FeatureRow(
        step_index=step_index,
        collision=float(features.collision),
        lane=int(features.lane),
        forward_speed_m_s=float(features.forward_speed),
        gap_m=float(features.gap) if np.isfinite(features.gap) else None,
        lane_change=float(features.lane_change),
        acceleration_change=float(features.acceleration_change),
        on_road=float(features.on_road),
    )


def hypothesis_library(network: TaskConditionedMLP, prior: TaskPrior, seed: int, count: int) -> BoundLibrary:
    """The robot's library: ``count`` tasks drawn from ``prior`` (the network's) with ``seed``, bound to the
    network."""
    tasks = sample_tasks(np.random.default_rng(seed), count, prior)
    return BoundLibrary(network, encode_tasks(tasks, prior))


class EpisodeSim:
    """The env and agent of one episode, stepped by the runner one decision at a time."""

    def __init__(self, spec: EpisodeSpec, network: TaskConditionedMLP, prior: TaskPrior = DEFAULT_PRIOR) -> None:
        """``prior`` is the task prior ``network`` was trained on (its manifest's)."""
        self.spec = spec
        self.env = InterjectHighwayEnv(
            config={"duration": spec.duration_s},
            render_mode="rgb_array" if spec.render else None,
            fast=spec.fast_road,
            task=default_task(),
            conditioned=True,
        )
        library = hypothesis_library(network, prior, spec.hypotheses_seed, spec.hypotheses_count)
        initial_belief = np.asarray(spec.initial_belief, dtype=float) if spec.initial_belief is not None else None
        self.agent = OnlineAgent(
            library,
            make_discrete_strategy(spec.method, spec.parameter),
            spec.beta,
            prior=initial_belief,
            repeat_rule=RepeatRule(spec.repeat_rule),
        )
        self.shield = safety_filter(spec.safety_steps)
        self.encoder = FrameEncoder()
        obs, _ = self.env.reset(seed=spec.seed)
        self.agent.observe(obs)
        self.step_index = 0
        self.sub_index = 0
        self.ended: str | None = None
        self._open: Decision | None = None

    @property
    def t_s(self) -> float:
        return float(self.env.time)

    @property
    def ego(self) -> EgoState:
        vehicle = self.env.vehicle
        return EgoState(speed_m_s=float(vehicle.speed), lane=int(vehicle.lane_index[2]))

    @property
    def frame_size(self) -> tuple[int, int]:
        return int(self.env.config["screen_width"]), int(self.env.config["screen_height"])

    def _rng(self, stream: int) -> np.random.Generator:
        spec = self.spec
        return np.random.default_rng([spec.seed, spec.stream_key, self.step_index, self.sub_index, stream])

    # -- decisions ------------------------------------------------------------------------------------------

    def decide(self, previews: bool = True) -> DecisionOut:
        """Act or ask at the current state; a query carries both options' previews and posteriors."""
        if self.ended is not None:
            raise RuntimeError("the episode has ended")
        belief_before = self.agent.belief.posterior().tolist()
        decision = self.agent.decide(self._rng(_DECISION_STREAM))
        if not decision.is_query:
            self._open = None
            if self.shield is not None:
                decision = dataclasses.replace(decision, action=self._executed_action())
            return self._out(decision, belief_before)
        self._open = decision
        a, b = (int(x) for x in decision.query_pair)
        left, right = (a, b) if self._rng(_SIDE_STREAM).random() < 0.5 else (b, a)
        belief_after = {}
        for chosen in (0, 1):
            belief = copy.deepcopy(self.agent.belief)
            option_q = decision.query_option_q
            belief.update(option_q[:, chosen], option_q[:, 1 - chosen], self.agent.beta)
            belief_after[(a, b)[chosen]] = belief.posterior().tolist()
        clips: dict[int, list[bytes]] = {}
        outcomes: dict[int, OptionOutcome] = {}
        if previews:  # a replay (previews=False) never shows the query, so it skips the rollouts
            for action in (a, b):
                preview = self.env.preview(action)
                last = preview.substeps[-1]
                outcomes[action] = OptionOutcome(lane=last.lane, speed_m_s=last.speed, crashed=preview.crashed)
                if self.spec.render:
                    clips[action] = self.encoder.encode_all(preview.frames)
        return dataclasses.replace(
            self._out(decision, belief_before),
            left_action=left,
            right_action=right,
            belief_after=belief_after,
            previews=clips,
            outcomes=outcomes,
        )

    def _out(self, decision: Decision, belief_before: list[float]) -> DecisionOut:
        """The decision as the runner and the store take it (a query's options and previews added after)."""
        pair = None
        if decision.pair is not None:
            first, second = decision.pair
            pair = (int(first), int(second))
        return DecisionOut(
            self.step_index,
            self.sub_index,
            self.t_s,
            decision.kind.value,
            int(decision.action),
            pair,
            float(decision.value),
            np.asarray(decision.scores, dtype=float).tolist(),
            belief_before,
            self.ego,
        )

    def _executed_action(self) -> int:
        """The action the car executes now: the robot's, unless the protocol's safety filter replaces it."""
        if self.shield is None:
            return self.agent.act()
        return self.shield.choose(self.env, self.agent.expected_q()).action

    def answer(self, chosen_action: int) -> None:
        """The person preferred ``chosen_action`` in the open query: Bayes update (Eq. 2), same state."""
        decision = self._open
        if decision is None or chosen_action not in decision.query_pair:
            raise RuntimeError(f"no open query with action {chosen_action}")
        self.agent.learn(decision, 0 if chosen_action == decision.query_pair[0] else 1)
        self._open = None
        self.sub_index += 1

    def timeout(self) -> DecisionOut:
        """Nobody answered the open query: act on the current belief (the decision after it, same state)."""
        decision = self._open
        if decision is None:
            raise RuntimeError("no open query")
        self._open = None
        self.sub_index += 1
        belief = self.agent.belief.posterior().tolist()
        return DecisionOut(
            self.step_index,
            self.sub_index,
            self.t_s,
            "act",
            self._executed_action(),
            None,
            float(decision.value),
            np.asarray(decision.scores, dtype=float).tolist(),
            belief,
            self.ego,
        )

    # -- stepping -------------------------------------------------------------------------------------------

    def execute(self, action: int, frames: bool = True) -> StepOut:
        """One decision step (15 sub-steps) with ``action``: live frames, ego rows, reward features, the next state."""
        env = self.env
        env.capture_frames = frames and self.spec.render
        obs, _, terminated, truncated, info = env.step(int(action))
        encoded = self.encoder.encode_all(env.frames) if env.capture_frames else []
        rows = [
            FrameRow(
                frame_index=self.step_index * STEP_FRAMES + k,
                t_s=sub.time,
                x_m=sub.x,
                y_m=sub.y,
                vx_m_s=float(sub.speed * np.cos(sub.heading)),
                vy_m_s=float(sub.speed * np.sin(sub.heading)),
                heading_rad=sub.heading,
                speed_m_s=sub.speed,
                lane_index=sub.lane,
                action=int(action),
                crashed=sub.crashed,
                on_road=sub.on_road,
            )
            for k, sub in enumerate(env.substeps)
        ]
        step = self.step_index
        features = feature_row(step, info["features"])
        self.step_index += 1
        self.sub_index = 0
        self._open = None
        self.ended = "crashed" if terminated else "time_up" if truncated else None
        if self.ended is None:
            self.agent.observe(obs)
        return StepOut(step, int(action), encoded, rows, self.ended, features)

    def still(self) -> bytes | None:
        """The current state as one encoded picture."""
        return self.encoder.encode(self.env.capture_frame()) if self.spec.render else None

    # -- replay ---------------------------------------------------------------------------------------------

    def replay(self, history: list[StoredDecision], on_step: Callable[[StepOut], None] | None = None) -> ResumeOut:
        """Redo the stored decisions in order (recomputing and checking each); stop before an open query.

        ``on_step`` (a researcher's replay of the drive) gets every executed step with its live frames, drawn
        and encoded as they were streamed; without it (a resume) nothing is drawn.
        """
        rows: list[FrameRow] = []
        features: list[FeatureRow] = []
        forced: DecisionOut | None = None
        for index, stored in enumerate(history):
            if (stored.step, stored.sub) != (self.step_index, self.sub_index):
                raise ReplayMismatchError(
                    f"stored decision {stored.step}.{stored.sub} but the replay stands at "
                    f"{self.step_index}.{self.sub_index}"
                )
            out = forced if forced is not None else self.decide(previews=False)
            forced = None
            if out.kind != stored.kind or (stored.kind == "act" and out.action != stored.action):
                raise ReplayMismatchError(f"decision {stored.step}.{stored.sub} replays as {out.kind} {out.action}")
            if stored.kind == "query":
                if out.pair != stored.pair:
                    raise ReplayMismatchError(f"query {stored.step}.{stored.sub} replays as pair {out.pair}")
                if stored.chosen_action is not None:
                    self.answer(stored.chosen_action)
                elif stored.timed_out:
                    forced = self.timeout()
                elif index != len(history) - 1:
                    raise ReplayMismatchError(f"open query {stored.step}.{stored.sub} is not the last decision")
                else:
                    self._open = None  # the runner asks again at this very decision
                continue
            step = self.execute(out.action, frames=on_step is not None)
            if on_step is not None:
                on_step(step)
            rows += step.rows
            features.append(step.features)
            if self.ended is not None:
                break
        return ResumeOut(
            self.step_index,
            self.sub_index,
            self.t_s,
            rows,
            self.still(),
            self.ended,
            self.frame_size,
            self.ego,
            features,
        )
