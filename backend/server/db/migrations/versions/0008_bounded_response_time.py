"""Response times are bounded by the server's clock: the column's comment (the data dictionary) says so

Revision ID: 0008
Revises: 0007
Create Date: 2027-01-10 10:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD_COMMENT = "From options shown to answer [ms]."
NEW_COMMENT = (
    "From options shown to answer [ms]: the browser's measure when it lies within the server's "
    "(shown_at to answered_at), else the server's."
)


def _comment(comment: str, previous: str) -> None:
    if op.get_bind().dialect.name != "postgresql":
        return  # SQLite keeps no column comments (and would have to rebuild the table to change nothing)
    op.alter_column(
        "queries",
        "response_time_ms",
        existing_type=sa.Float(),
        existing_nullable=True,
        comment=comment,
        existing_comment=previous,
    )


def upgrade() -> None:
    _comment(NEW_COMMENT, OLD_COMMENT)


def downgrade() -> None:
    _comment(OLD_COMMENT, NEW_COMMENT)
