"""Step features: what the driving reward reads at every executed policy step, so episodes can be scored later

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-14 12:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "step_features",
        sa.Column("episode_id", sa.Integer(), nullable=False, comment="Episode."),
        sa.Column(
            "step_index",
            sa.Integer(),
            nullable=False,
            comment="Executed policy step (1 Hz), from 0; its ego frames are 15 k .. 15 k + 14.",
        ),
        sa.Column("collision", sa.Float(), nullable=False, comment="1 if the ego car has collided, else 0."),
        sa.Column("lane", sa.Integer(), nullable=False, comment="Target lane of the ego car, 0 = leftmost."),
        sa.Column("forward_speed_m_s", sa.Float(), nullable=False, comment="Ego speed times cos(heading) [m/s]."),
        sa.Column(
            "gap_m",
            sa.Float(),
            nullable=True,
            comment="Distance to the car ahead in the ego lane [m]; empty: no car ahead (an infinite gap).",
        ),
        sa.Column("lane_change", sa.Float(), nullable=False, comment="1 if the step began a lane change, else 0."),
        sa.Column(
            "acceleration_change",
            sa.Float(),
            nullable=False,
            comment="1 if the step changed the longitudinal command to faster or slower, else 0.",
        ),
        sa.Column(
            "on_road",
            sa.Float(),
            nullable=False,
            comment="1 if the ego car is on the road, else 0 (multiplies the reward).",
        ),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"], name=op.f("fk_step_features_episode_id_episodes")),
        sa.PrimaryKeyConstraint("episode_id", "step_index", name=op.f("pk_step_features")),
    )


def downgrade() -> None:
    op.drop_table("step_features")
