"""A stored drive re-simulated for the researcher: the frames the participant saw, and its queries in order.

Every episode is a pure function of its stored spec (seed, method, hypothesis library, the block's belief)
and its stored decisions (:mod:`.sim`), so :func:`replay_episode` rebuilds it in this process, draws every
live frame off screen exactly as the runner streamed it (same env, same encoder), and checks each
recomputed decision against the stored one on the way (:class:`~.sim.ReplayMismatchError`). Reading the
episode (:func:`load_episode`) only reads: a replay never takes the episode's lease or writes a row, so it
can watch a drive that is still running (up to its last stored decision).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.server.db.engine import Database
from backend.server.db.models import Decision, EgoFrame, Episode, Participant, Query, Study
from backend.server.episodes.sim import EpisodeSim, ReplayMismatchError
from backend.server.episodes.spec import EpisodeSpec, FrameRow, ResumeOut, StepOut, StoredDecision
from backend.server.episodes.store import episode_spec, stored_history
from backend.server.errors import ConflictError, NotFoundError
from backend.server.services.studies import ProtocolCache, get_study
from backend.server.ws.messages import CloseReason

FRAME_ROW_FIELDS = tuple(FrameRow.__dataclass_fields__)


@dataclass(frozen=True)
class StoredQuery:
    """One query as the participant met it: the options on screen, what became of it, how long they took."""

    step: int
    sub: int
    t_s: float
    """Simulated time of the decision that asked [s]."""
    left_action: int
    right_action: int
    status: str
    """answered, timed_out or open."""
    chosen_action: int | None
    chosen_side: str | None
    response_time_ms: float | None


@dataclass(frozen=True)
class StoredEpisode:
    """What a replay needs from the database, read in one transaction."""

    study_slug: str
    public_id: str
    status: str
    spec: EpisodeSpec
    history: list[StoredDecision]
    queries: list[StoredQuery]
    model_sha256: str
    task_prior: str | None
    ego_frames: list[FrameRow]
    """The ego rows stored while it was driven (what a replay must reproduce exactly)."""


@dataclass(frozen=True)
class Replay:
    """A re-simulated drive: the first picture, every executed step with its live frames, where it ended."""

    episode: StoredEpisode
    still: bytes
    """The picture sent before the drive started (behind the countdown)."""
    steps: list[StepOut]
    end: ResumeOut

    @property
    def rows(self) -> list[FrameRow]:
        return [row for step in self.steps for row in step.rows]

    def check_stored_frames(self) -> None:
        """Refuse a replay whose ego rows differ from the stored ones (ReplayMismatchError): the stored rows
        must be exactly the replay's first ones (all of them once the drive has ended)."""
        stored, replayed = self.episode.ego_frames, self.rows
        for index, (again, before) in enumerate(zip(replayed, stored, strict=False)):
            if again != before:
                raise ReplayMismatchError(f"ego frame {index} replays as {again}, stored as {before}")
        if len(replayed) < len(stored) or (self.end.ended is not None and len(replayed) != len(stored)):
            raise ReplayMismatchError(f"the replay has {len(replayed)} ego frames, the stored drive {len(stored)}")


def _find_episode(session: Session, study: Study, episode_id: str) -> Episode:
    """The study's episode by public id (as exports and the dashboard name it) or by row id."""
    in_study = select(Episode).join(Participant, Participant.id == Episode.participant_id)
    in_study = in_study.where(Participant.study_id == study.id)
    episode = session.scalars(in_study.where(Episode.public_id == episode_id)).one_or_none()
    if episode is None and episode_id.isdigit():
        episode = session.scalars(in_study.where(Episode.id == int(episode_id))).one_or_none()
    if episode is None:
        raise NotFoundError(f"study {study.slug!r} has no episode {episode_id!r}", code="unknown_episode")
    return episode


def _queries(session: Session, episode_id: int) -> list[StoredQuery]:
    rows = session.execute(
        select(Decision, Query)
        .join(Query, Query.decision_id == Decision.id)
        .where(Query.episode_id == episode_id)
        .order_by(Decision.step_index, Decision.sub_index)
    ).all()
    return [
        StoredQuery(
            decision.step_index,
            decision.sub_index,
            decision.t_s,
            query.left_action,
            query.right_action,
            query.status.value,
            query.chosen_action,
            query.chosen_side.value if query.chosen_side is not None else None,
            query.response_time_ms,
        )
        for decision, query in rows
    ]


def load_episode(db: Database, slug: str, episode_id: str, fast_road: bool = True) -> StoredEpisode:
    """Read episode ``episode_id`` of study ``slug`` (404 if either is unknown; 409 if it was never started,
    so there is nothing to replay). ``fast_road`` as the server ran (its default; the two roads agree)."""
    with db.session() as session:
        study = get_study(session, slug)
        episode = _find_episode(session, study, episode_id)
        if episode.model_sha256 is None:
            raise ConflictError(f"episode {episode.public_id} was never started: nothing to replay", code="not_started")
        protocol = ProtocolCache().protocol_of(study)
        frames = session.scalars(
            select(EgoFrame).where(EgoFrame.episode_id == episode.id).order_by(EgoFrame.frame_index)
        ).all()
        return StoredEpisode(
            study.slug,
            episode.public_id,
            episode.status.value,
            episode_spec(session, protocol, episode, fast_road),
            stored_history(session, episode.id),
            _queries(session, episode.id),
            episode.model_sha256,
            episode.task_prior,
            [FrameRow(**{name: getattr(frame, name) for name in FRAME_ROW_FIELDS}) for frame in frames],
        )


def replay_episode(stored: StoredEpisode, model_dir: Path) -> Replay:
    """Re-simulate ``stored`` with the driving artifact in ``model_dir``, drawing every live frame.

    A drive stored with other weights or another task prior than the artifact's is refused (409): it would
    not be the same drive.
    """
    from models.driving.artifact import load_network, load_task_prior, read_manifest

    sha256 = read_manifest(model_dir)["sha256"]
    if stored.model_sha256 != sha256:
        raise ConflictError(
            f"episode {stored.public_id} was driven with model {stored.model_sha256[:12]}, not {sha256[:12]} "
            f"in {model_dir}: point the replay at the artifact it used",
            code=CloseReason.MODEL_CHANGED,
        )
    prior = load_task_prior(model_dir)
    if stored.task_prior is not None and stored.task_prior != prior.name:
        raise ConflictError(
            f"episode {stored.public_id} drew its hypotheses from task prior {stored.task_prior}, not {prior.name}",
            code=CloseReason.MODEL_CHANGED,
        )
    sim = EpisodeSim(replace(stored.spec, render=True), load_network(model_dir), prior)
    still = sim.still()
    if still is None:
        raise RuntimeError("a rendering simulation drew no picture")
    steps: list[StepOut] = []
    end = sim.replay(stored.history, steps.append)
    sim.env.close()
    return Replay(stored, still, steps, end)
