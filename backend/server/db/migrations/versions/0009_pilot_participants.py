"""Pilot participants: links and participants of pilot runs are marked, so analysis and counterbalancing skip them

Revision ID: 0009
Revises: 0008
Create Date: 2027-01-12 21:30:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # SQLite adds a column with a constant default in place (recreate="never" asks for just that): recreating
    # ``participants``, batch mode's way for a boolean column, would fail on the rows that refer to it.
    with op.batch_alter_table("entry_links", recreate="never") as batch:
        batch.add_column(
            sa.Column(
                "is_pilot",
                sa.Boolean(),
                server_default=sa.false(),
                nullable=False,
                comment="The link admits a pilot participant (the researcher trying the study), who is marked pilot.",
            )
        )
    with op.batch_alter_table("participants", recreate="never") as batch:
        batch.add_column(
            sa.Column(
                "is_pilot",
                sa.Boolean(),
                server_default=sa.false(),
                nullable=False,
                comment=(
                    "A pilot participant (entered through a pilot link): left out of counterbalancing, and of the "
                    "analysis unless asked for."
                ),
            )
        )


def downgrade() -> None:
    # SQLite (3.35 and later) drops a plain column in place; see upgrade() for why not by recreating the table.
    with op.batch_alter_table("participants", recreate="never") as batch:
        batch.drop_column("is_pilot")
    with op.batch_alter_table("entry_links", recreate="never") as batch:
        batch.drop_column("is_pilot")
