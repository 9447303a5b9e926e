"""Counterbalancing: which order of the conditions, and which row of the scenario order, a new participant gets.

The design is a list of orders (all permutations, or the rows of a Williams balanced Latin square). A
new participant gets the order with the fewest participants who completed it or are still taking part;
drop-outs (inactive longer than the protocol allows) no longer count, so their slot goes to the next
person. Pilot participants (pilot links) never count: piloting a study leaves its balance as it was. A
protocol whose blocks drive their seeds in a Latin-square order (``episodes.order``) balances the rows of
that square the same way, independently of the condition order (:mod:`backend.envs.scenarios`). The caller
holds the study's write lock (see :func:`backend.server.services.studies.lock_study`), so two concurrent
entries cannot both take the last free slot of one order.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Literal

from sqlalchemy import func, select, update
from sqlalchemy.orm import InstrumentedAttribute, Session

from backend.envs.scenarios import williams_square
from backend.server.db.models import Participant, ParticipantStatus

Scheme = Literal["all_orders", "latin_square"]


def condition_orders(n: int, scheme: Scheme) -> list[tuple[int, ...]]:
    """The design's orders, each a tuple of 0-based condition indices."""
    if scheme == "all_orders":
        return list(itertools.permutations(range(n)))
    return williams_square(n)


@dataclass(frozen=True)
class OrderLoad:
    """How many participants hold an order."""

    order_index: int
    completed: int = 0
    active: int = 0

    @property
    def taken(self) -> int:
        return self.completed + self.active


def pick_order(loads: Sequence[OrderLoad]) -> int:
    """The least-taken order; ties go to the one with fewer completions, then to the lowest index."""
    if not loads:
        raise ValueError("no orders to choose from")
    return min(loads, key=lambda load: (load.taken, load.completed, load.order_index)).order_index


def release_dropouts(session: Session, study_id: int, inactive_after_s: float, now: datetime) -> int:
    """Mark active participants idle for longer than ``inactive_after_s`` as dropped; return how many."""
    cutoff = now - timedelta(seconds=inactive_after_s)
    result = session.execute(
        update(Participant)
        .where(
            Participant.study_id == study_id,
            Participant.status == ParticipantStatus.ACTIVE,
            Participant.last_seen_at < cutoff,
        )
        .values(status=ParticipantStatus.DROPPED)
        .execution_options(synchronize_session=False)
    )
    return int(getattr(result, "rowcount", 0) or 0)


def order_loads(
    session: Session, study_id: int, n_orders: int, column: InstrumentedAttribute[int] = Participant.order_index
) -> list[OrderLoad]:
    """Completed and active participants per order of one study (``column``: which design's row they hold),
    pilots left out."""
    rows = session.execute(
        select(column, Participant.status, func.count())
        .where(
            Participant.study_id == study_id,
            Participant.is_pilot.is_(False),
            Participant.status.in_([ParticipantStatus.ACTIVE, ParticipantStatus.COMPLETED]),
        )
        .group_by(column, Participant.status)
    ).all()
    completed = dict.fromkeys(range(n_orders), 0)
    active = dict.fromkeys(range(n_orders), 0)
    for order_index, status, count in rows:
        if 0 <= order_index < n_orders:
            (completed if status == ParticipantStatus.COMPLETED else active)[order_index] += count
    return [OrderLoad(index, completed[index], active[index]) for index in range(n_orders)]


def assign_order(session: Session, study_id: int, n_orders: int, inactive_after_s: float, now: datetime) -> int:
    """Release drop-outs, then pick the order for a new participant (caller holds the study lock)."""
    release_dropouts(session, study_id, inactive_after_s, now)
    return pick_order(order_loads(session, study_id, n_orders))


def assign_scenario_row(session: Session, study_id: int, n_rows: int) -> int:
    """The least-taken row of the scenario-order design for a new participant (after :func:`assign_order`,
    which has released the drop-outs; the caller holds the study lock)."""
    return pick_order(order_loads(session, study_id, n_rows, Participant.scenario_order_index))
