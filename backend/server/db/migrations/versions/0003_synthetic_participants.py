"""Synthetic participants: links and participants of simulated participants (interject bots) are marked

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 00:20:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("entry_links") as batch:
        batch.add_column(
            sa.Column(
                "is_synthetic",
                sa.Boolean(),
                server_default=sa.false(),
                nullable=False,
                comment="The link admits a simulated participant (interject bots), who is marked synthetic.",
            )
        )
    with op.batch_alter_table("participants") as batch:
        batch.add_column(
            sa.Column(
                "is_synthetic",
                sa.Boolean(),
                server_default=sa.false(),
                nullable=False,
                comment="A simulated participant (interject bots), entered through a synthetic link; not a person.",
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.drop_column("is_synthetic")
    with op.batch_alter_table("entry_links") as batch:
        batch.drop_column("is_synthetic")
