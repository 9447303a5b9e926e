"""Scenario order: each episode records which of its block's scenarios it drives, each participant the key of
their scenario order (the protocol's episodes.order)

Episodes stored before this revision were driven in the fixed order (the block's seeds as listed), so their
scenario is their position in the block, and their participants' key is 0.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 10:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SCENARIO_INDEX_COMMENT = (
    "Which of the block's scenarios it drives: the index of its seed in the block's seed list (0-based;"
    " 0 for practice); equal to episode_index in a fixed order and in every episode from before revision 0007."
)
SCENARIO_ORDER_INDEX_COMMENT = (
    "The participant's key of the scenario order (episodes.order): latin_square: their row of the design;"
    " shuffled: their entry number in the study, which seeds the shuffles; fixed: 0 (and before revision 0007)."
)


def upgrade() -> None:
    # Both columns are added with a constant default, which SQLite does in place: recreating ``episodes`` or
    # ``participants`` (what batch mode does for anything else) would fail on the rows that refer to them.
    with op.batch_alter_table("participants") as batch:
        batch.add_column(
            sa.Column(
                "scenario_order_index",
                sa.Integer(),
                server_default="0",
                nullable=False,
                comment=SCENARIO_ORDER_INDEX_COMMENT,
            )
        )
    with op.batch_alter_table("episodes") as batch:
        batch.add_column(
            sa.Column(
                "scenario_index", sa.Integer(), server_default="0", nullable=False, comment=SCENARIO_INDEX_COMMENT
            )
        )
    op.execute("UPDATE episodes SET scenario_index = episode_index")


def downgrade() -> None:
    # SQLite (3.35 and later) drops a plain column in place; see upgrade() for why not by recreating the table.
    with op.batch_alter_table("episodes", recreate="never") as batch:
        batch.drop_column("scenario_index")
    with op.batch_alter_table("participants", recreate="never") as batch:
        batch.drop_column("scenario_order_index")
