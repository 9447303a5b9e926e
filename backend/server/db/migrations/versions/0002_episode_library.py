"""Episodes record the robot's hypothesis library and Q-network

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 00:30:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "hypotheses_seed",
                sa.Integer(),
                nullable=True,
                comment="Seed of the robot's task hypotheses drawn from the prior (set at first start).",
            )
        )
        batch_op.add_column(
            sa.Column("hypotheses_count", sa.Integer(), nullable=True, comment="Number of task hypotheses N.")
        )
        batch_op.add_column(
            sa.Column(
                "model_sha256", sa.String(length=64), nullable=True, comment="sha256 of the Q-network weights used."
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.drop_column("model_sha256")
        batch_op.drop_column("hypotheses_count")
        batch_op.drop_column("hypotheses_seed")
