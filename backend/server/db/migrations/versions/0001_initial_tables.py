"""Initial tables

Revision ID: 0001
Revises:
Create Date: 2026-12-12 23:05:17.804919
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "studies",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id of the study."),
        sa.Column("slug", sa.String(length=63), nullable=False, comment="URL name of the study (/s/<slug>)."),
        sa.Column("title", sa.String(length=300), nullable=False, comment="Title from the protocol."),
        sa.Column("protocol_text", sa.Text(), nullable=False, comment="Exact YAML text of the protocol."),
        sa.Column(
            "protocol_sha256", sa.String(length=64), nullable=False, comment="Hex sha256 of protocol_text (UTF-8)."
        ),
        sa.Column("is_open", sa.Boolean(), nullable=False, comment="Whether new participants may enter."),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False, comment="When registered [UTC]."),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_studies")),
        sa.UniqueConstraint("slug", name=op.f("uq_studies_slug")),
    )
    op.create_table(
        "participants",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id of the participant."),
        sa.Column("public_id", sa.String(length=32), nullable=False, comment="Pseudonymous id used in exports."),
        sa.Column("study_id", sa.Integer(), nullable=False, comment="Study entered."),
        sa.Column(
            "entry_kind",
            sa.Enum("prolific", "link", "anonymous", name="entry_kind", native_enum=False, length=20),
            nullable=False,
            comment="How they entered: prolific, link (one-time code) or anonymous.",
        ),
        sa.Column(
            "external_id",
            sa.String(length=128),
            nullable=False,
            comment="PROLIFIC_PID, the link's row id, or a generated id; one record per external id.",
        ),
        sa.Column("prolific_study_id", sa.String(length=128), nullable=True, comment="STUDY_ID of the study link."),
        sa.Column(
            "prolific_session_id", sa.String(length=128), nullable=True, comment="SESSION_ID of the latest entry."
        ),
        sa.Column(
            "token_sha256",
            sa.String(length=64),
            nullable=False,
            comment="sha256 of the participant's current bearer token (the token is not kept).",
        ),
        sa.Column(
            "status",
            sa.Enum(
                "active", "completed", "declined", "dropped", name="participant_status", native_enum=False, length=20
            ),
            nullable=False,
            comment="active, completed, declined or dropped.",
        ),
        sa.Column("order_index", sa.Integer(), nullable=False, comment="Row of the counterbalancing design (0-based)."),
        sa.Column("page_index", sa.Integer(), nullable=False, comment="Position of the current page in the plan."),
        sa.Column(
            "attention_check_passed",
            sa.Boolean(),
            nullable=True,
            comment="Answer to the attention check was the expected one (empty until answered).",
        ),
        sa.Column("entry_count", sa.Integer(), nullable=False, comment="Entries so far (1 + resumptions)."),
        sa.Column("entered_at", sa.DateTime(timezone=True), nullable=False, comment="First entry [UTC]."),
        sa.Column("last_seen_at", sa.DateTime(timezone=True), nullable=False, comment="Last request [UTC]."),
        sa.Column(
            "completed_at", sa.DateTime(timezone=True), nullable=True, comment="When the last page was reached [UTC]."
        ),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"], name=op.f("fk_participants_study_id_studies")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_participants")),
        sa.UniqueConstraint("public_id", name=op.f("uq_participants_public_id")),
        sa.UniqueConstraint(
            "study_id", "entry_kind", "external_id", name=op.f("uq_participants_study_id_entry_kind_external_id")
        ),
        sa.UniqueConstraint("token_sha256", name=op.f("uq_participants_token_sha256")),
    )
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_participants_study_id"), ["study_id"], unique=False)

    op.create_table(
        "condition_assignments",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("participant_id", sa.Integer(), nullable=False, comment="Participant."),
        sa.Column(
            "block_index", sa.Integer(), nullable=False, comment="Position of the block in their order (0-based)."
        ),
        sa.Column(
            "block_label", sa.String(length=60), nullable=False, comment="What the participant saw, e.g. 'Car B'."
        ),
        sa.Column(
            "condition_id", sa.String(length=40), nullable=False, comment="Protocol condition id (never shown to them)."
        ),
        sa.Column("method", sa.String(length=20), nullable=False, comment="evoi, uncertainty or random."),
        sa.Column("parameters", sa.JSON(), nullable=False, comment="Method parameter by name, e.g. {'c': 0.05}."),
        sa.Column("beta", sa.Float(), nullable=False, comment="Precision of the robot's Boltzmann model (Eq. 1)."),
        sa.Column("repeat_rule", sa.String(length=20), nullable=False, comment="Repeat rule: exclude or reuse."),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name=op.f("fk_condition_assignments_participant_id_participants")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_condition_assignments")),
        sa.UniqueConstraint(
            "participant_id", "block_index", name=op.f("uq_condition_assignments_participant_id_block_index")
        ),
    )
    op.create_table(
        "entry_links",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id of the one-time link."),
        sa.Column("study_id", sa.Integer(), nullable=False, comment="Study the link enters."),
        sa.Column("code_sha256", sa.String(length=64), nullable=False, comment="sha256 of the link code."),
        sa.Column(
            "note", sa.String(length=200), nullable=True, comment="Researcher's note (e.g. whom it was sent to)."
        ),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False, comment="When generated [UTC]."),
        sa.Column(
            "participant_id", sa.Integer(), nullable=True, comment="Participant who used it (empty while unused)."
        ),
        sa.Column("used_at", sa.DateTime(timezone=True), nullable=True, comment="First use [UTC]."),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name=op.f("fk_entry_links_participant_id_participants")
        ),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"], name=op.f("fk_entry_links_study_id_studies")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_entry_links")),
        sa.UniqueConstraint("code_sha256", name=op.f("uq_entry_links_code_sha256")),
        sa.UniqueConstraint("participant_id", name=op.f("uq_entry_links_participant_id")),
    )
    with op.batch_alter_table("entry_links", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_entry_links_study_id"), ["study_id"], unique=False)

    op.create_table(
        "episodes",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("public_id", sa.String(length=32), nullable=False, comment="Opaque id the browser connects with."),
        sa.Column("participant_id", sa.Integer(), nullable=False, comment="Participant."),
        sa.Column(
            "page_id",
            sa.String(length=40),
            nullable=False,
            comment="Plan page, e.g. 'block-1-episode-3' or 'practice'.",
        ),
        sa.Column("is_practice", sa.Boolean(), nullable=False, comment="Practice drive (not part of any block)."),
        sa.Column("block_index", sa.Integer(), nullable=True, comment="Block (0-based; empty for practice)."),
        sa.Column("episode_index", sa.Integer(), nullable=False, comment="Position within the block (0-based)."),
        sa.Column("condition_id", sa.String(length=40), nullable=False, comment="Protocol condition id."),
        sa.Column("method", sa.String(length=20), nullable=False, comment="evoi, uncertainty or random."),
        sa.Column("parameters", sa.JSON(), nullable=False, comment="Method parameter by name."),
        sa.Column("beta", sa.Float(), nullable=False, comment="Precision of the robot's Boltzmann model (Eq. 1)."),
        sa.Column("repeat_rule", sa.String(length=20), nullable=False, comment="Repeat rule: exclude or reuse."),
        sa.Column("seed", sa.Integer(), nullable=False, comment="Scenario seed (replay from seed + executed actions)."),
        sa.Column("duration_s", sa.Float(), nullable=False, comment="Planned length [s] (simulated)."),
        sa.Column(
            "status",
            sa.Enum(
                "pending", "running", "completed", "abandoned", name="episode_status", native_enum=False, length=20
            ),
            nullable=False,
            comment="pending, running, completed or abandoned.",
        ),
        sa.Column("attempts", sa.Integer(), nullable=False, comment="Times a worker started or resumed it."),
        sa.Column(
            "lease_owner", sa.String(length=64), nullable=True, comment="Worker holding the episode (empty: none)."
        ),
        sa.Column(
            "lease_expires_at", sa.DateTime(timezone=True), nullable=True, comment="End of the worker's lease [UTC]."
        ),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True, comment="First start [UTC]."),
        sa.Column("completed_at", sa.DateTime(timezone=True), nullable=True, comment="End [UTC]."),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name=op.f("fk_episodes_participant_id_participants")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_episodes")),
        sa.UniqueConstraint("participant_id", "page_id", name=op.f("uq_episodes_participant_id_page_id")),
        sa.UniqueConstraint("public_id", name=op.f("uq_episodes_public_id")),
    )
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_episodes_participant_id"), ["participant_id"], unique=False)

    op.create_table(
        "survey_answers",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("participant_id", sa.Integer(), nullable=False, comment="Participant."),
        sa.Column(
            "page_id", sa.String(length=40), nullable=False, comment="Plan page, e.g. 'pre-survey', 'block-2-survey'."
        ),
        sa.Column(
            "survey",
            sa.Enum("pre", "block", "final", name="survey_kind", native_enum=False, length=20),
            nullable=False,
            comment="pre, block or final.",
        ),
        sa.Column("block_index", sa.Integer(), nullable=True, comment="Block rated (0-based; empty for pre/final)."),
        sa.Column("item_id", sa.String(length=40), nullable=False, comment="Protocol item id (or 'attention_check')."),
        sa.Column("item_kind", sa.String(length=10), nullable=False, comment="likert, choice, number or text."),
        sa.Column("value_number", sa.Float(), nullable=True, comment="Likert point (1..points) or number answer."),
        sa.Column("value_text", sa.Text(), nullable=True, comment="Choice value or free text."),
        sa.Column("page_time_ms", sa.Float(), nullable=True, comment="Time the page was open, client clock [ms]."),
        sa.Column("answered_at", sa.DateTime(timezone=True), nullable=False, comment="When stored [UTC]."),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name=op.f("fk_survey_answers_participant_id_participants")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_survey_answers")),
        sa.UniqueConstraint(
            "participant_id", "page_id", "item_id", name=op.f("uq_survey_answers_participant_id_page_id_item_id")
        ),
    )
    op.create_table(
        "client_events",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("participant_id", sa.Integer(), nullable=False, comment="Participant."),
        sa.Column("episode_id", sa.Integer(), nullable=True, comment="Episode, if during one."),
        sa.Column(
            "client_event_id", sa.String(length=64), nullable=False, comment="Client's id of the event (stored once)."
        ),
        sa.Column(
            "kind", sa.String(length=20), nullable=False, comment="focus, blur, hidden, visible, reconnect, resize, ..."
        ),
        sa.Column("page_id", sa.String(length=40), nullable=True, comment="Page open at the time."),
        sa.Column("client_time_ms", sa.Float(), nullable=True, comment="Client clock, Unix epoch [ms]."),
        sa.Column("detail", sa.JSON(), nullable=True, comment="Small event-specific data."),
        sa.Column("received_at", sa.DateTime(timezone=True), nullable=False, comment="When stored [UTC]."),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"], name=op.f("fk_client_events_episode_id_episodes")),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name=op.f("fk_client_events_participant_id_participants")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_client_events")),
        sa.UniqueConstraint(
            "participant_id", "client_event_id", name=op.f("uq_client_events_participant_id_client_event_id")
        ),
    )
    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_client_events_participant_id"), ["participant_id"], unique=False)

    op.create_table(
        "decisions",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("episode_id", sa.Integer(), nullable=False, comment="Episode."),
        sa.Column("step_index", sa.Integer(), nullable=False, comment="Decision point (1 Hz policy step), from 0."),
        sa.Column(
            "sub_index", sa.Integer(), nullable=False, comment="0 for the first decision at the state, +1 per answer."
        ),
        sa.Column("t_s", sa.Float(), nullable=False, comment="Simulated time of the decision [s]."),
        sa.Column(
            "kind",
            sa.Enum("act", "query", name="decision_kind", native_enum=False, length=20),
            nullable=False,
            comment="act or query.",
        ),
        sa.Column("action", sa.Integer(), nullable=True, comment="Action taken (act decisions)."),
        sa.Column("query_a", sa.Integer(), nullable=True, comment="First action of the asked pair (query decisions)."),
        sa.Column("query_b", sa.Integer(), nullable=True, comment="Second action of the asked pair."),
        sa.Column("value", sa.Float(), nullable=False, comment="The score the rule compared with its threshold."),
        sa.Column(
            "scores", sa.JSON(), nullable=False, comment="Every candidate's score (EVOI matrix, variances, ...)."
        ),
        sa.Column("belief_before", sa.JSON(), nullable=False, comment="Posterior over the hypotheses, sums to 1."),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False, comment="When stored [UTC]."),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"], name=op.f("fk_decisions_episode_id_episodes")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_decisions")),
        sa.UniqueConstraint(
            "episode_id", "step_index", "sub_index", name=op.f("uq_decisions_episode_id_step_index_sub_index")
        ),
    )
    with op.batch_alter_table("decisions", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_decisions_episode_id"), ["episode_id"], unique=False)

    op.create_table(
        "ego_frames",
        sa.Column("episode_id", sa.Integer(), nullable=False, comment="Episode."),
        sa.Column("frame_index", sa.Integer(), nullable=False, comment="Simulation frame (15 Hz), from 0."),
        sa.Column("t_s", sa.Float(), nullable=False, comment="Simulated time since the episode began [s]."),
        sa.Column("x_m", sa.Float(), nullable=False, comment="Ego longitudinal position [m]."),
        sa.Column("y_m", sa.Float(), nullable=False, comment="Ego lateral position [m]."),
        sa.Column("vx_m_s", sa.Float(), nullable=False, comment="Ego longitudinal velocity [m/s]."),
        sa.Column("vy_m_s", sa.Float(), nullable=False, comment="Ego lateral velocity [m/s]."),
        sa.Column("heading_rad", sa.Float(), nullable=False, comment="Ego heading [rad]."),
        sa.Column("speed_m_s", sa.Float(), nullable=False, comment="Ego speed [m/s]."),
        sa.Column("lane_index", sa.Integer(), nullable=False, comment="Lane of the ego car, 0 = leftmost."),
        sa.Column(
            "action", sa.Integer(), nullable=True, comment="Meta-action in effect (0..4), empty before the first."
        ),
        sa.Column("crashed", sa.Boolean(), nullable=False, comment="The ego car has collided."),
        sa.Column("on_road", sa.Boolean(), nullable=False, comment="The ego car is on the road."),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"], name=op.f("fk_ego_frames_episode_id_episodes")),
        sa.PrimaryKeyConstraint("episode_id", "frame_index", name=op.f("pk_ego_frames")),
    )
    op.create_table(
        "queries",
        sa.Column("id", sa.Integer(), nullable=False, comment="Row id."),
        sa.Column("episode_id", sa.Integer(), nullable=False, comment="Episode."),
        sa.Column("decision_id", sa.Integer(), nullable=False, comment="Decision that asked."),
        sa.Column("action_a", sa.Integer(), nullable=False, comment="First action of the pair, as decided."),
        sa.Column("action_b", sa.Integer(), nullable=False, comment="Second action of the pair."),
        sa.Column("left_action", sa.Integer(), nullable=False, comment="Action shown on the left of the screen."),
        sa.Column("right_action", sa.Integer(), nullable=False, comment="Action shown on the right of the screen."),
        sa.Column(
            "status",
            sa.Enum("open", "answered", "timed_out", name="query_status", native_enum=False, length=20),
            nullable=False,
            comment="open, answered or timed_out.",
        ),
        sa.Column("chosen_action", sa.Integer(), nullable=True, comment="Action the person preferred."),
        sa.Column(
            "chosen_side",
            sa.Enum("left", "right", name="screen_side", native_enum=False, length=20),
            nullable=True,
            comment="Side of the screen they picked.",
        ),
        sa.Column("response_time_ms", sa.Float(), nullable=True, comment="From options shown to answer [ms]."),
        sa.Column("shown_at", sa.DateTime(timezone=True), nullable=False, comment="When the options were sent [UTC]."),
        sa.Column(
            "answered_at", sa.DateTime(timezone=True), nullable=True, comment="When the answer was stored [UTC]."
        ),
        sa.Column("belief_before", sa.JSON(), nullable=False, comment="Posterior before the answer."),
        sa.Column("belief_after", sa.JSON(), nullable=True, comment="Posterior after the answer."),
        sa.Column(
            "idempotency_key",
            sa.String(length=64),
            nullable=True,
            comment="Client key of the answer; a resent answer is stored once.",
        ),
        sa.ForeignKeyConstraint(["decision_id"], ["decisions.id"], name=op.f("fk_queries_decision_id_decisions")),
        sa.ForeignKeyConstraint(["episode_id"], ["episodes.id"], name=op.f("fk_queries_episode_id_episodes")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_queries")),
        sa.UniqueConstraint("decision_id", name=op.f("uq_queries_decision_id")),
        sa.UniqueConstraint("episode_id", "idempotency_key", name=op.f("uq_queries_episode_id_idempotency_key")),
    )
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_queries_episode_id"), ["episode_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_queries_episode_id"))

    op.drop_table("queries")
    op.drop_table("ego_frames")
    with op.batch_alter_table("decisions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_decisions_episode_id"))

    op.drop_table("decisions")
    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_client_events_participant_id"))

    op.drop_table("client_events")
    op.drop_table("survey_answers")
    with op.batch_alter_table("episodes", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_episodes_participant_id"))

    op.drop_table("episodes")
    with op.batch_alter_table("entry_links", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_entry_links_study_id"))

    op.drop_table("entry_links")
    op.drop_table("condition_assignments")
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_participants_study_id"))

    op.drop_table("participants")
    op.drop_table("studies")
