"""Hand-built study databases with known answers, written through the server's own tables."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.envs.highway import RewardFeatures
from backend.envs.tasks import DEFAULT_PRIOR
from backend.server.db import models as m
from backend.server.db.base import Base


@dataclass
class EpisodeSpec:
    """One episode: per-frame (lane, speed, crashed), its query decisions (step, sub, a, b, shown) and the
    reward features of its executed steps (rows of ``step_features``, an infinite gap stored empty); its
    scenario (default: its position, as in a fixed order) and seed (default: its number in the participant's
    list)."""

    condition: str
    block_index: int
    episode_index: int = 0
    frames: list[tuple[int, float, bool]] = field(default_factory=list)
    query_decisions: list[tuple[int, int, int, int, bool]] = field(default_factory=list)
    steps: list[RewardFeatures] = field(default_factory=list)
    status: str = "completed"
    practice: bool = False
    scenario_index: int | None = None
    seed: int | None = None


@dataclass
class ParticipantSpec:
    public_id: str
    priority: str
    preferred_lane: int
    preferred_speed: float
    order: list[str]
    likert: dict[str, dict[str, int]] = field(default_factory=dict)
    episodes: list[EpisodeSpec] = field(default_factory=list)
    synthetic: bool = False
    pilot: bool = False


METHODS = {"ours": "evoi", "uncertainty": "uncertainty", "random": "random"}


def build_database(
    path: Path, participants: list[ParticipantSpec], slug: str = "study", task_prior: str | None = DEFAULT_PRIOR.name
) -> str:
    """Create a SQLite database at ``path`` holding one study with ``participants``; returns its URL.

    Every episode records ``task_prior`` as its network's (None: a database from before revision 0006)."""
    url = f"sqlite:///{path}"
    engine = sa.create_engine(url)
    Base.metadata.create_all(engine)
    with Session(engine) as session:
        study = m.Study(slug=slug, title="Test", protocol_text="slug: study\n", protocol_sha256="ab" * 32)
        session.add(study)
        session.flush()
        for number, spec in enumerate(participants):
            person = m.Participant(
                public_id=spec.public_id,
                study_id=study.id,
                entry_kind=m.EntryKind.ANONYMOUS,
                external_id=f"x{number}",
                token_sha256=f"{number:064d}",
                status=m.ParticipantStatus.COMPLETED,
                order_index=0,
                is_synthetic=spec.synthetic,
                is_pilot=spec.pilot,
            )
            session.add(person)
            session.flush()
            for block, condition in enumerate(spec.order):
                session.add(
                    m.ConditionAssignment(
                        participant_id=person.id,
                        block_index=block,
                        block_label=f"Car {'ABC'[block]}",
                        condition_id=condition,
                        method=METHODS[condition],
                        parameters={},
                        beta=10.0,
                        repeat_rule="exclude",
                    )
                )
            pre = {
                "preferred_lane": (None, str(spec.preferred_lane)),
                "priority": (None, spec.priority),
                "preferred_speed_m_s": (spec.preferred_speed, None),
                "gender": (None, "other"),
            }
            for item, (number_value, text_value) in pre.items():
                session.add(
                    m.SurveyAnswer(
                        participant_id=person.id,
                        page_id="pre-survey",
                        survey=m.SurveyKind.PRE,
                        item_id=item,
                        item_kind="number" if number_value is not None else "choice",
                        value_number=number_value,
                        value_text=text_value,
                    )
                )
            for condition, items in spec.likert.items():
                block = spec.order.index(condition)
                for item, value in items.items():
                    session.add(
                        m.SurveyAnswer(
                            participant_id=person.id,
                            page_id=f"block-{block + 1}-survey",
                            survey=m.SurveyKind.BLOCK,
                            block_index=block,
                            item_id=item,
                            item_kind="likert",
                            value_number=float(value),
                        )
                    )
            for k, episode in enumerate(spec.episodes):
                row = m.Episode(
                    public_id=f"{spec.public_id}-e{k}",
                    participant_id=person.id,
                    page_id=f"page-{k}",
                    is_practice=episode.practice,
                    block_index=None if episode.practice else episode.block_index,
                    episode_index=episode.episode_index,
                    scenario_index=episode.episode_index if episode.scenario_index is None else episode.scenario_index,
                    condition_id=episode.condition,
                    method=METHODS[episode.condition],
                    parameters={},
                    beta=10.0,
                    repeat_rule="exclude",
                    seed=k if episode.seed is None else episode.seed,
                    duration_s=1.0,
                    status=m.EpisodeStatus(episode.status),
                    task_prior=task_prior,
                )
                session.add(row)
                session.flush()
                for index, (lane, speed, crashed) in enumerate(episode.frames):
                    session.add(
                        m.EgoFrame(
                            episode_id=row.id,
                            frame_index=index,
                            t_s=index / 15,
                            x_m=0.0,
                            y_m=0.0,
                            vx_m_s=speed,
                            vy_m_s=0.0,
                            heading_rad=0.0,
                            speed_m_s=speed,
                            lane_index=lane,
                            action=1,
                            crashed=crashed,
                            on_road=True,
                        )
                    )
                for index, features in enumerate(episode.steps):
                    session.add(
                        m.StepFeatures(
                            episode_id=row.id,
                            step_index=index,
                            collision=features.collision,
                            lane=features.lane,
                            forward_speed_m_s=features.forward_speed,
                            gap_m=features.gap if math.isfinite(features.gap) else None,
                            lane_change=features.lane_change,
                            acceleration_change=features.acceleration_change,
                            on_road=features.on_road,
                        )
                    )
                for step, sub, a, b, shown in episode.query_decisions:
                    decision = m.Decision(
                        episode_id=row.id,
                        step_index=step,
                        sub_index=sub,
                        t_s=float(step),
                        kind=m.DecisionKind.QUERY,
                        query_a=a,
                        query_b=b,
                        value=0.1,
                        scores=[],
                        belief_before=[1.0],
                    )
                    session.add(decision)
                    session.flush()
                    if shown:
                        session.add(
                            m.Query(
                                episode_id=row.id,
                                decision_id=decision.id,
                                action_a=a,
                                action_b=b,
                                left_action=a,
                                right_action=b,
                                status=m.QueryStatus.ANSWERED,
                                chosen_action=a,
                                chosen_side=m.ScreenSide.LEFT,
                                response_time_ms=900.0,
                                belief_before=[1.0],
                                belief_after=[1.0],
                                idempotency_key=f"{row.id}-{decision.id}",
                            )
                        )
        session.commit()
    engine.dispose()
    return url
