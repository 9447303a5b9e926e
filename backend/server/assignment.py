"""Counterbalancing: which order of the conditions a new participant gets.

The design is a list of orders (all permutations, or the rows of a Williams balanced Latin square). A
new participant gets the order with the fewest participants who completed it or are still taking part;
drop-outs (inactive longer than the protocol allows) no longer count, so their slot goes to the next
person. The caller holds the study's write lock (see :func:`backend.server.services.studies.lock_study`),
so two concurrent entries cannot both take the last free slot of one order.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Literal

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from backend.server.db.models import Participant, ParticipantStatus

Scheme = Literal["all_orders", "latin_square"]


def williams_square(n: int) -> list[tuple[int, ...]]:
    """Rows of a Williams design: every condition in every position equally often, and every condition
    follows every other equally often (first-order carry-over balance). n rows for even n, 2n for odd n."""
    if n < 1:
        raise ValueError("a design needs at least one condition")
    first = [0]
    low, high = 1, n - 1
    for position in range(1, n):
        if position % 2:
            first.append(low)
            low += 1
        else:
            first.append(high)
            high -= 1
    rows = [tuple((value + shift) % n for value in first) for shift in range(n)]
    if n % 2:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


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


def order_loads(session: Session, study_id: int, n_orders: int) -> list[OrderLoad]:
    """Completed and active participants per order of one study."""
    rows = session.execute(
        select(Participant.order_index, Participant.status, func.count())
        .where(
            Participant.study_id == study_id,
            Participant.status.in_([ParticipantStatus.ACTIVE, ParticipantStatus.COMPLETED]),
        )
        .group_by(Participant.order_index, Participant.status)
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
