"""Lease history: every claim, renewal and release of an episode lease, append-only

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14 10:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "episode_lease_events",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id (increases with time)."),
        sa.Column("episode_id", sa.Integer(), nullable=False, comment="Episode."),
        sa.Column(
            "owner", sa.String(length=64), nullable=False, comment="Server process (host:pid:random) holding the lease."
        ),
        sa.Column("attempt", sa.Integer(), nullable=False, comment="The episode's attempt number during this tenure."),
        sa.Column(
            "kind",
            sa.Enum("claim", "renew", "release", name="lease_event_kind", native_enum=False, length=20),
            nullable=False,
            comment="claim, renew or release.",
        ),
        sa.Column(
            "at", sa.DateTime(timezone=True), nullable=False, comment="When it happened, by the database's clock [UTC]."
        ),
        sa.Column(
            "expires_at",
            sa.DateTime(timezone=True),
            nullable=True,
            comment="End of the lease after a claim or renewal [UTC]; empty for a release.",
        ),
        sa.ForeignKeyConstraint(
            ["episode_id"], ["episodes.id"], name=op.f("fk_episode_lease_events_episode_id_episodes")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_episode_lease_events")),
    )
    with op.batch_alter_table("episode_lease_events", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_episode_lease_events_episode_id"), ["episode_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("episode_lease_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_episode_lease_events_episode_id"))
    op.drop_table("episode_lease_events")
