"""Screening: the connection and device check's figures per participant, and the screened_out status

Revision ID: 0010
Revises: 0009
Create Date: 2027-01-14 10:00:00.000000
"""

from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op
from sqlalchemy.types import TypeEngine

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD_STATUS_COMMENT = "active, completed, declined or dropped."
NEW_STATUS_COMMENT = "active, completed, declined, dropped or screened_out (failed the connection and device check)."

COLUMNS: list[tuple[str, TypeEngine[Any], str]] = [
    (
        "screening_round_trip_ms",
        sa.Float(),
        "Median round trip the connection check measured against the server [ms] (empty: no check).",
    ),
    (
        "screening_throughput_mbit_s",
        sa.Float(),
        "Download throughput the connection check measured from the server [Mbit/s].",
    ),
    ("screening_viewport_width_px", sa.Integer(), "Browser viewport width at the check [CSS px]."),
    ("screening_viewport_height_px", sa.Integer(), "Browser viewport height at the check [CSS px]."),
    (
        "screening_touch_only",
        sa.Boolean(),
        "The device had a touch screen and no fine pointer (mouse, trackpad) at the check.",
    ),
    (
        "screening_failed",
        sa.String(length=100),
        "What the check failed, comma-separated (round_trip, throughput, viewport, touch_only); empty when it"
        " passed or did not run.",
    ),
    ("screened_at", sa.DateTime(timezone=True), "When the check was reported [UTC]."),
]


def _status_comment(comment: str, previous: str) -> None:
    if op.get_bind().dialect.name != "postgresql":
        return  # SQLite keeps no column comments
    op.alter_column(
        "participants",
        "status",
        existing_type=sa.String(length=20),
        existing_nullable=False,
        comment=comment,
        existing_comment=previous,
    )


def upgrade() -> None:
    # Nullable columns without a default: SQLite adds them in place (recreate="never"; recreating
    # ``participants`` would fail on the rows that refer to it). The status is a plain string column
    # (no native enum, no constraint), so the new value needs no change to it.
    with op.batch_alter_table("participants", recreate="never") as batch:
        for name, kind, comment in COLUMNS:
            batch.add_column(sa.Column(name, kind, nullable=True, comment=comment))
    _status_comment(NEW_STATUS_COMMENT, OLD_STATUS_COMMENT)


def downgrade() -> None:
    # A screened-out participant has no status the older revisions know: they become declined (stopped
    # after consent, holding no counterbalancing slot), which is what those revisions can say of them.
    op.execute(sa.text("UPDATE participants SET status = 'declined' WHERE status = 'screened_out'"))
    _status_comment(OLD_STATUS_COMMENT, NEW_STATUS_COMMENT)
    with op.batch_alter_table("participants", recreate="never") as batch:
        for name, _, _ in reversed(COLUMNS):
            batch.drop_column(name)
