"""Episodes record the task prior of their Q-network, which the analysis needs to score stated preferences

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-13 10:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "task_prior",
                sa.String(length=16),
                nullable=True,
                comment="Task prior the Q-network was trained on (its manifest's); empty before revision 0006.",
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.drop_column("task_prior")
