"""The bots against a real ``interject serve`` (development network, a short protocol, SQLite): they pass the
connection check, complete, every answer they sent is stored exactly once, their rows are marked synthetic (and
exported so), and an interrupted run started again re-enters each bot as the same participant and finishes."""

from __future__ import annotations

import asyncio
import io
import subprocess
import sys
import textwrap
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import httpx
import pyarrow.csv as pa_csv
import pytest
from sqlalchemy import func, select

from analysis.bots import BotSettings, run_bots
from backend.server.db.models import Decision, Episode, Participant, Query, QueryStatus, SurveyAnswer
from backend.server.settings import PROJECT_ROOT
from tests.server.conftest import ADMIN_TOKEN
from tests.server.live import LiveServer

pytestmark = pytest.mark.slow

BOT_STUDY = textwrap.dedent(
    """\
    slug: bots
    title: Bot study
    conditions:
      - {id: cond_alpha, method: random, p: 0.5}
      - {id: cond_beta, method: evoi, c: 0.001}
    episodes: {per_condition: 1, duration_s: 4, seeds: [3], countdown_s: 0}
    entry: {prolific: true, links: false, anonymous: false}
    consent: {text: Please agree.}
    pre_survey:
      title: About you
      items:
        - id: gender
          kind: choice
          text: Gender
          options: [{value: female, label: Female}, {value: male, label: Male}, {value: non_binary, label: Non-binary},
                    {value: undisclosed, label: Prefer not to say}]
        - id: preferred_lane
          kind: choice
          text: Which lane?
          options: [{value: "0", label: Leftmost}, {value: "1", label: Second}, {value: "2", label: Third},
                    {value: "3", label: Rightmost}]
        - {id: preferred_speed_m_s, kind: number, text: "Speed?", min: 20, max: 30, unit: m/s}
        - id: priority
          kind: choice
          text: Lane or speed?
          options: [{value: lane, label: Lane}, {value: speed, label: Speed}]
    block_survey:
      title: About this car
      items:
        - {id: important_points, kind: likert, text: Important points.}
        - {id: drove_well, kind: likert, text: It drove well.}
    final_survey:
      title: End
      items: [{id: comments, kind: text, text: "Comments?", required: false}]
    attention_check: {text: "Please select 'Somewhat agree' here.", expected: 5, after_block: 1}
    hypotheses: {count: 30, seed: 1}
    screening: {}
    """
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from tests.devmodel import export_development_network

    tmp_path = tmp_path_factory.mktemp("bots")
    protocol = tmp_path / "bots.yaml"
    protocol.write_text(BOT_STUDY, encoding="utf-8")
    model = export_development_network(tmp_path / "model")
    live = LiveServer(
        protocol,
        f"sqlite:///{tmp_path / 'bots.sqlite3'}",
        tmp_path / "var",
        model,
        tmp_path / "server.log",
        env={"INTERJECT_SYNTHETIC_STREAM_SPEED": "4"},  # the bots' drives stream 4x faster than real time
    )
    live.start()
    yield live
    live.stop()


def _settings(server: LiveServer, seed: int) -> BotSettings:
    return BotSettings(base_url=server.url, slug="bots", seed=seed, answer_time_scale=0.04)


def _stored_answers(server: LiveServer, participant_ids: set[str]) -> Counter:
    with server.database.session() as session:
        rows = session.execute(
            select(Episode.public_id, Decision.step_index, Decision.sub_index, Query.chosen_side)
            .join(Query, Query.decision_id == Decision.id)
            .join(Episode, Episode.id == Decision.episode_id)
            .join(Participant, Participant.id == Episode.participant_id)
            .where(Query.status == QueryStatus.ANSWERED, Participant.public_id.in_(participant_ids))
        ).all()
    return Counter((episode, f"q{step}-{sub}", side.value) for episode, step, sub, side in rows)


def test_two_bots_complete_and_everything_they_sent_is_stored_once_and_synthetic(server: LiveServer, tmp_path: Path):
    results = asyncio.run(run_bots(_settings(server, 1), 2, ADMIN_TOKEN, concurrency=2, state_file=tmp_path / "s.json"))
    assert [r.status for r in results] == ["completed", "completed"]
    ids = {r.participant_id for r in results}
    sent = Counter(
        (episode, query_id, side)
        for r in results
        for episode, d in r.drives.items()
        for query_id, side in d.answers.items()
    )
    assert sum(sent.values()) > 0
    assert _stored_answers(server, ids) == sent
    assert all(
        d.acknowledged == d.answers and d.end["status"] == "completed" for r in results for d in r.drives.values()
    )

    with server.database.session() as session:
        participants = session.scalars(select(Participant).where(Participant.public_id.in_(ids))).all()
        stored_items = Counter(
            (pid, page, item, number if number is not None else text)
            for pid, page, item, number, text in session.execute(
                select(
                    Participant.public_id,
                    SurveyAnswer.page_id,
                    SurveyAnswer.item_id,
                    SurveyAnswer.value_number,
                    SurveyAnswer.value_text,
                )
                .join(Participant, Participant.id == SurveyAnswer.participant_id)
                .where(Participant.public_id.in_(ids))
            ).all()
        )
    assert all(p.is_synthetic and p.status.value == "completed" and p.attention_check_passed for p in participants)
    # The connection check, measured for real over loopback, let them on.
    assert all(p.screening_failed is None and p.screening_round_trip_ms is not None for p in participants)
    assert all(p.screening_throughput_mbit_s is not None and p.screening_throughput_mbit_s > 1 for p in participants)
    sent_items = Counter(
        (r.participant_id, page, item, value)
        for r in results
        for page, answers in r.surveys.items()
        for item, value in answers.items()
    )
    assert stored_items == sent_items
    for r in results:  # the pre-survey states the persona the bot answers by
        survey = r.surveys["pre-survey"]
        assert (survey["preferred_lane"], survey["priority"]) == (str(r.persona.preferred_lane), r.persona.priority)
        assert survey["preferred_speed_m_s"] == r.persona.preferred_speed_m_s

    export = httpx.get(
        f"{server.url}/api/v1/admin/studies/bots/export/participants?format=csv",
        headers={"Authorization": f"Bearer {ADMIN_TOKEN}"},
    )
    table = pa_csv.read_csv(io.BytesIO(export.content)).to_pylist()
    assert {row["public_id"]: row["is_synthetic"] for row in table if row["public_id"] in ids} == dict.fromkeys(
        ids, True
    )


def test_an_interrupted_run_resumes_as_the_same_participants(server: LiveServer, tmp_path: Path):
    state = tmp_path / "state.json"
    with server.database.session() as session:
        earlier = set(session.scalars(select(Participant.public_id)).all())

    # The first run is the command line, killed (SIGKILL) mid-drive once a bot has had an answer stored.
    command = [sys.executable, "-m", "backend.cli", "bots", "--url", server.url, "--study", "bots", "-n", "2"]
    command += ["--seed", "2", "--admin-token", ADMIN_TOKEN, "--state", str(state)]
    first = subprocess.Popen(command, cwd=PROJECT_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while not _answered(server, earlier) and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.2)
        assert first.poll() is None, "the first run ended before it could be interrupted"
    finally:
        first.kill()
        first.wait()
    assert state.is_file()
    results = asyncio.run(run_bots(_settings(server, 2), 2, ADMIN_TOKEN, concurrency=2, state_file=state))
    assert [r.status for r in results] == ["completed", "completed"]
    ids = {r.participant_id for r in results}
    with server.database.session() as session:
        participants = session.scalars(select(Participant).where(Participant.public_id.in_(ids))).all()
        per_decision = session.execute(
            select(func.count())
            .select_from(Query)
            .join(Episode, Episode.id == Query.episode_id)
            .join(Participant, Participant.id == Episode.participant_id)
            .where(Participant.public_id.in_(ids))
            .group_by(Query.decision_id)
        ).scalars()
        open_queries = session.scalar(
            select(func.count())
            .select_from(Query)
            .join(Episode, Episode.id == Query.episode_id)
            .join(Participant, Participant.id == Episode.participant_id)
            .where(Participant.public_id.in_(ids), Query.status != QueryStatus.ANSWERED)
        )
    assert len(participants) == 2 and all(p.is_synthetic for p in participants)
    assert max(p.entry_count for p in participants) >= 2  # re-entered with the same link, not a new participant
    assert set(per_decision) <= {1} and open_queries == 0
    stored = _stored_answers(server, ids)
    resent = Counter((e, q, s) for r in results for e, d in r.drives.items() for q, s in d.answers.items())
    assert set(resent) <= set(stored) and set(stored.values()) == {1}


def _answered(server: LiveServer, earlier: set[str]) -> bool:
    """Whether a participant who entered after ``earlier`` has an answered query."""
    with server.database.session() as session:
        answered = session.scalars(
            select(Participant.public_id)
            .join(Episode, Episode.participant_id == Participant.id)
            .join(Query, Query.episode_id == Episode.id)
            .where(Query.status == QueryStatus.ANSWERED)
        ).all()
    return bool(set(answered) - earlier)
