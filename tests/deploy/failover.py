"""What a run of simulated participants through a killed instance must leave in the database, and its figures.

Shared by the scale test (two processes behind nginx) and the image test (two containers behind nginx):
every participant completes, every survey item and acknowledged answer is stored exactly once (nothing
nobody sent), every episode completes, no two lease tenures of an episode overlap, and each episode the
killed instance held was cut there and claimed and finished by the survivor. Instances are told apart by
the lease owner (``host:pid:random``, backend/server/episodes/service.py) through ``instance_of``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from sqlalchemy import func, select

from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.models import Decision, Episode, EpisodeStatus, Participant, Query, QueryStatus, SurveyAnswer
from tests.deploy.leases import lease_history, overlaps
from tests.deploy.participants import Participant as SimulatedParticipant


def running_leases(database: Database) -> dict[str, set[int]]:
    """Running episodes (row ids) by the owner of their unexpired lease."""
    with database.session() as session:
        rows = session.execute(
            select(Episode.id, Episode.lease_owner).where(
                Episode.status == EpisodeStatus.RUNNING, Episode.lease_expires_at > utcnow()
            )
        ).all()
    held: dict[str, set[int]] = {}
    for episode_id, owner in rows:
        if owner is not None:
            held.setdefault(owner, set()).add(episode_id)
    return held


def public_ids(database: Database, row_ids: set[int]) -> dict[str, int]:
    with database.session() as session:
        rows = session.execute(select(Episode.public_id, Episode.id).where(Episode.id.in_(row_ids))).all()
    return dict(rows)


def stored_answers(database: Database) -> Counter:
    with database.session() as session:
        rows = session.execute(
            select(Episode.public_id, Decision.step_index, Decision.sub_index, Query.chosen_side)
            .join(Query, Query.decision_id == Decision.id)
            .join(Episode, Episode.id == Decision.episode_id)
            .where(Query.status == QueryStatus.ANSWERED)
        ).all()
    return Counter((episode, f"q{step}-{sub}", side.value) for episode, step, sub, side in rows)


def stored_items(database: Database) -> Counter:
    with database.session() as session:
        rows = session.execute(
            select(Participant.public_id, SurveyAnswer.page_id, SurveyAnswer.item_id, SurveyAnswer.value_number)
            .add_columns(SurveyAnswer.value_text)
            .join(Participant, Participant.id == SurveyAnswer.participant_id)
        ).all()
    return Counter((pid, page, item, number if number is not None else text) for pid, page, item, number, text in rows)


def check_stored(database: Database, participants: list[SimulatedParticipant], episodes: int) -> int:
    """Everyone completed; items and acknowledged answers stored exactly once; returns the answers acknowledged."""
    assert [p.walk.final_state["status"] for p in participants] == ["completed"] * len(participants)
    sent_items = Counter(
        (p.walk.participant_id, page, item, value)
        for p in participants
        for page, answers in p.walk.answers.items()
        for item, value in answers.items()
    )
    assert stored_items(database) == sent_items

    connections = [c for p in participants for c in p.connections]
    acknowledged = {(c.episode_id, a["query_id"], a["side"]) for c in connections for a in c.result.acks}
    sent = {(c.episode_id, a["query_id"], a["side"]) for c in connections for a in c.result.answers}
    stored = stored_answers(database)
    assert acknowledged, "no question was answered: the test proves nothing about answers"
    assert acknowledged <= set(stored) <= sent
    assert set(stored.values()) == {1}
    with database.session() as session:
        statuses = session.scalars(select(Episode.status)).all()
        assert set(statuses) == {EpisodeStatus.COMPLETED} and len(statuses) == episodes
        unique = session.scalar(select(func.count(func.distinct(Query.decision_id))))
        assert unique == session.scalar(select(func.count()).select_from(Query))
    return len(acknowledged)


def check_failover(
    database: Database,
    participants: list[SimulatedParticipant],
    episodes: int,
    victim_rows: set[int],
    instance_of: Callable[[str], str],
    victim: str,
    survivor: str,
    killed_at: float,
    killed_at_db,
) -> dict:
    """Every check of the module docstring; the run's figures (delays in seconds)."""
    answers = check_stored(database, participants, episodes)
    history = lease_history(database)
    assert overlaps(history) == []
    takeovers = []
    for row_id in victim_rows:
        held = [t for t in history if t.episode_id == row_id]
        assert instance_of(held[-2].owner) == victim and not held[-2].released  # cut by the kill
        assert instance_of(held[-1].owner) == survivor and held[-1].released  # resumed and finished
        assert held[-1].attempt > held[-2].attempt
        takeovers.append((held[-1].start - killed_at_db).total_seconds())

    connections = [c for p in participants for c in p.connections]
    delays = []
    for public_id in public_ids(database, victim_rows):
        resumed = [c.first_frame_at for c in connections if c.episode_id == public_id and c.first_frame_at]
        resumed = [t for t in resumed if t > killed_at]
        assert resumed, f"episode {public_id} never drove again after the kill"
        delays.append(min(resumed) - killed_at)
    return {
        "participants": len(participants),
        "episodes_on_killed_instance": len(victim_rows),
        "takeover_delays_s": sorted(round(d, 2) for d in takeovers),
        "resume_delays_s": sorted(round(d, 2) for d in delays),
        "reconnections": sum(len({c.episode_id for c in p.connections}) < len(p.connections) for p in participants),
        "answers_acknowledged": answers,
        "lease_tenures": len(history),
        "overlapping_tenures": 0,
        "instances_that_held_leases": sorted({instance_of(t.owner) for t in history}),
    }
