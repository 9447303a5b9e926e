"""Stored studies: registering a protocol at start, finding a study by slug, parsing its stored protocol once."""

from __future__ import annotations

from threading import Lock

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.server.db.models import Participant, Study
from backend.server.errors import NotFoundError
from backend.server.protocol import LoadedProtocol, Protocol, parse_protocol


class StudyChangedError(RuntimeError):
    """The protocol file of a study with participants differs from the stored one (refused at start)."""


class ProtocolCache:
    """Protocols of stored studies, parsed once per text (the stored text, not the file, is the truth)."""

    def __init__(self) -> None:
        self._by_sha: dict[str, Protocol] = {}
        self._lock = Lock()

    def protocol_of(self, study: Study) -> Protocol:
        with self._lock:
            protocol = self._by_sha.get(study.protocol_sha256)
            if protocol is None:
                protocol = parse_protocol(study.protocol_text, source=f"study {study.slug}").protocol
                self._by_sha[study.protocol_sha256] = protocol
            return protocol


def register_study(session: Session, loaded: LoadedProtocol) -> Study:
    """Store (or reopen) the study of a protocol file.

    A study's protocol may only change while nobody has entered it: data already collected must stay
    stamped with the protocol that produced them. Give a changed study a new slug instead.
    """
    protocol = loaded.protocol
    study = session.scalars(select(Study).where(Study.slug == protocol.slug).with_for_update()).one_or_none()
    if study is None:
        study = Study(
            slug=protocol.slug,
            title=protocol.title,
            protocol_text=loaded.text,
            protocol_sha256=loaded.sha256,
            is_open=True,
        )
        session.add(study)
    elif study.protocol_sha256 != loaded.sha256:
        entered = session.scalar(select(func.count()).select_from(Participant).where(Participant.study_id == study.id))
        if entered:
            raise StudyChangedError(
                f"the protocol of study {protocol.slug!r} differs from the one {entered} participant(s) entered "
                f"(stored sha256 {study.protocol_sha256[:12]}, file {loaded.sha256[:12]}); "
                "give the changed protocol a new slug"
            )
        study.title = protocol.title
        study.protocol_text = loaded.text
        study.protocol_sha256 = loaded.sha256
        study.is_open = True
    else:
        study.is_open = True
    session.commit()
    return study


def get_study(session: Session, slug: str, *, lock: bool = False) -> Study:
    """The study called ``slug``; ``lock`` takes its row lock (PostgreSQL) to serialise entries."""
    query = select(Study).where(Study.slug == slug)
    if lock:
        query = query.with_for_update()
    study = session.scalars(query).one_or_none()
    if study is None:
        raise NotFoundError(f"no study called {slug!r}", code="study_not_found")
    return study
