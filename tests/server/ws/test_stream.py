"""The episode WebSocket against a real ``interject serve`` process (uvicorn), on SQLite and PostgreSQL.

Whole participants drive every episode over the socket: every answer and survey item sent is stored exactly
once, with decisions (every candidate's score), queries (pair, on-screen order, response time, belief
before and after), 15 Hz ego frames and one row of reward features per step. A SIGKILL mid-episode loses no
acknowledged answer, and the resumed episode's kinematics and step features equal an uninterrupted run's.
"""

from __future__ import annotations

import json
import random
import threading
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import select
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection

from backend.envs.scenarios import ordered_seeds
from backend.server.db.models import (
    Decision,
    EgoFrame,
    Episode,
    Participant,
    Query,
    QueryStatus,
    StepFeatures,
    SurveyAnswer,
)
from backend.server.episodes.spec import EpisodeSpec, FeatureRow, FrameRow
from backend.server.protocol import parse_protocol
from models.driving.artifact import load_network
from tests.protocols import FINAL_SURVEY, small_protocol
from tests.server.conftest import METHOD_WORDS
from tests.server.episodes.offline import drive_offline
from tests.server.live import LiveServer
from tests.server.stream_client import Drive, drive, open_stream
from tests.server.walk import socket_finisher, strings_in, walk_participant

pytestmark = pytest.mark.slow

DRIVE_STUDY = small_protocol(
    "drive",
    ["{id: cond_alpha, method: evoi, c: 0.001}", "{id: cond_beta, method: random, p: 0.4}"],
    "{per_condition: 2, duration_s: 4, seeds: [3, 4], countdown_s: 0}",
    FINAL_SURVEY + "hypotheses: {count: 60, seed: 5}\n",
)

ONE_EPISODE = small_protocol(
    "resume",
    ["{id: cond_alpha, method: random, p: 0.4}"],
    "{per_condition: 1, duration_s: 8, seeds: [6], countdown_s: 0}",
)

ORDERED = small_protocol(
    "ordered",
    ["{id: cond_alpha, method: random, p: 0}"],
    "{per_condition: 2, duration_s: 2, seeds: [3, 4], countdown_s: 0, order: latin_square}",
    "hypotheses: {count: 10, seed: 1}\n",
)


def _server(tmp_path: Path, database_url: str, model_dir: Path, text: str, **env: str) -> LiveServer:
    protocol_file = tmp_path / "protocol.yaml"
    protocol_file.write_text(text, encoding="utf-8")
    return LiveServer(protocol_file, database_url, tmp_path / "var", model_dir, tmp_path / "server.log", env=env)


@pytest.fixture
def drive_server(tmp_path: Path, database_url: str, dev_model_dir: Path) -> Iterator[LiveServer]:
    # a 1 s lease is renewed every third of a second: renewals race every step and the episode's end
    server = _server(tmp_path, database_url, dev_model_dir, DRIVE_STUDY, INTERJECT_EPISODE_LEASE_S="1")
    server.start()
    yield server
    server.stop()


def _enter(server: LiveServer, slug: str) -> tuple[str, dict]:
    """A new anonymous participant past consent: (token, current episode page)."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        token = client.post(f"/api/v1/studies/{slug}/entries", json={}).json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
        state = client.get("/api/v1/participant/state", headers=headers).json()
    return token, next(p for p in state["pages"] if p["id"] == state["current_page_id"])


def _stored_answers(server: LiveServer) -> Counter:
    with server.database.session() as session:
        rows = session.execute(
            select(Episode.public_id, Decision.step_index, Decision.sub_index, Query.chosen_side)
            .join(Query, Query.decision_id == Decision.id)
            .join(Episode, Episode.id == Decision.episode_id)
            .where(Query.status == QueryStatus.ANSWERED)
        ).all()
    return Counter((episode, f"q{step}-{sub}", side.value) for episode, step, sub, side in rows)


def _sent_answers(episode_id: str, result: Drive) -> Counter:
    return Counter((episode_id, answer["query_id"], answer["side"]) for answer in result.answers)


def test_whole_participants_over_http_and_websocket_are_stored_exactly_once(drive_server: LiveServer):
    protocol = parse_protocol(DRIVE_STUDY).protocol
    drives: list[Drive] = []
    finish = socket_finisher(drive_server.ws_url, drives)

    def one(index: int):
        with httpx.Client(base_url=drive_server.url, timeout=30) as client:
            return walk_participant(client, "drive", {}, finish, protocol, random.Random(index))

    with ThreadPoolExecutor(max_workers=2) as pool:
        walks = list(pool.map(one, range(2)))
    assert all(walk.final_state["status"] == "completed" for walk in walks)

    sent_items = Counter(
        (walk.participant_id, page, item, value)
        for walk in walks
        for page, answers in walk.answers.items()
        for item, value in answers.items()
    )
    with drive_server.database.session() as session:
        stored_items = Counter(
            (pid, page, item, number if number is not None else text)
            for pid, page, item, number, text in session.execute(
                select(
                    Participant.public_id,
                    SurveyAnswer.page_id,
                    SurveyAnswer.item_id,
                    SurveyAnswer.value_number,
                    SurveyAnswer.value_text,
                ).join(Participant, Participant.id == SurveyAnswer.participant_id)
            ).all()
        )
    assert stored_items == sent_items

    by_episode = {result.hello["episode_id"]: result for result in drives}
    assert len(by_episode) == 2 * 4
    sent = sum((_sent_answers(episode, result) for episode, result in by_episode.items()), Counter())
    assert sum(sent.values()) > 0
    assert _stored_answers(drive_server) == sent
    assert set(sent.values()) == {1}
    for result in by_episode.values():
        assert [ack["query_id"] for ack in result.acks] == [answer["query_id"] for answer in result.answers]
        assert not any(ack["duplicate"] for ack in result.acks)
        assert result.live_frames == [(step, index) for step in range(4) for index in range(15)]
        assert result.end["status"] == "completed" and result.close_code == 1000

    leaked = {*METHOD_WORDS, "cond_alpha", "cond_beta", "threshold", "beta", "parameters"}
    texts = [s.lower() for result in drives for message in result.texts for s in strings_in(message)]
    texts += [s.lower() for walk in walks for s in strings_in(walk.bodies)]
    assert not [s for s in texts for word in leaked if word in s]

    with drive_server.database.session() as session:
        episodes = session.scalars(select(Episode).order_by(Episode.participant_id, Episode.page_id)).all()
        for episode in episodes:
            assert episode.status.value == "completed"
            assert (episode.hypotheses_count, episode.hypotheses_seed, episode.attempts) == (60, 5, 1)
            frames = session.scalars(
                select(EgoFrame.frame_index).where(EgoFrame.episode_id == episode.id).order_by(EgoFrame.frame_index)
            ).all()
            assert frames == list(range(60))
            steps = session.scalars(
                select(StepFeatures.step_index)
                .where(StepFeatures.episode_id == episode.id)
                .order_by(StepFeatures.step_index)
            ).all()
            assert steps == list(range(4))
            decisions = session.scalars(select(Decision).where(Decision.episode_id == episode.id)).all()
            assert all(np.isclose(sum(d.belief_before), 1.0) and len(d.belief_before) == 60 for d in decisions)
            for decision in decisions:
                if episode.method == "evoi":
                    assert np.asarray(decision.scores).shape == (5, 5)  # every pair's EVOI
            queries = session.scalars(select(Query).where(Query.episode_id == episode.id)).all()
            for query in queries:
                assert {query.left_action, query.right_action} == {query.action_a, query.action_b}
                assert query.chosen_action == (
                    query.left_action if query.chosen_side.value == "left" else query.right_action
                )
                # the client claims 250 ms; the server keeps it only within its own interval (shown to received)
                server_ms = (query.answered_at - query.shown_at).total_seconds() * 1000
                assert query.response_time_ms == pytest.approx(min(250.0, server_ms))
                assert np.isclose(sum(query.belief_after), 1.0) and query.belief_after != query.belief_before
        _assert_belief_carries_over_within_blocks(session, episodes)
    for episode_id, result in by_episode.items():
        _assert_speeds_and_outcomes_are_the_stored_kinematics(drive_server, episode_id, result)


def _assert_speeds_and_outcomes_are_the_stored_kinematics(server: LiveServer, episode_id: str, result: Drive) -> None:
    """``action`` carries the car's state at the decision (the last frame of the step before); every option's
    outcome is a lane and a plausible speed; ``hello`` carries the state the drive starts from."""
    rows = {row.frame_index: row for row in _frame_rows(server, episode_id)}
    actions = [m for m in result.texts if m["type"] == "action"]
    assert [m["step"] for m in actions] == [0, 1, 2, 3]
    assert (result.hello["speed_m_s"], result.hello["lane"]) == (actions[0]["speed_m_s"], actions[0]["lane"])
    for message in actions[1:]:
        before = rows[message["step"] * 15 - 1]
        assert (message["speed_m_s"], message["lane"]) == (before.speed_m_s, before.lane_index)
    for query in (m for m in result.texts if m["type"] == "query"):
        for side in ("left", "right"):
            outcome = query[side]["outcome"]
            assert outcome["lane"] in range(4) and 10 <= outcome["speed_m_s"] <= 40
            assert isinstance(outcome["crashed"], bool)


def _assert_belief_carries_over_within_blocks(session, episodes: list[Episode]) -> None:
    checked = 0
    for second in (e for e in episodes if e.episode_index == 1):
        first = next(
            e
            for e in episodes
            if e.participant_id == second.participant_id
            and e.block_index == second.block_index
            and e.episode_index == 0
        )
        last_answer = session.scalars(
            select(Query.belief_after)
            .join(Decision, Decision.id == Query.decision_id)
            .where(Query.episode_id == first.id, Query.status == QueryStatus.ANSWERED)
            .order_by(Decision.step_index.desc(), Decision.sub_index.desc())
        ).first()
        opening = session.scalars(
            select(Decision.belief_before).where(
                Decision.episode_id == second.id, Decision.step_index == 0, Decision.sub_index == 0
            )
        ).one()
        if last_answer is None:
            assert np.allclose(opening, 1 / 60)
        else:
            assert np.allclose(opening, last_answer, rtol=0, atol=1e-12)
            checked += 1
    assert checked > 0


def _frame_rows(server: LiveServer, episode_id: str) -> list[FrameRow]:
    with server.database.session() as session:
        row_id = session.scalars(select(Episode.id).where(Episode.public_id == episode_id)).one()
        frames = session.scalars(select(EgoFrame).where(EgoFrame.episode_id == row_id).order_by(EgoFrame.frame_index))
        fields = FrameRow.__dataclass_fields__
        return [FrameRow(**{name: getattr(frame, name) for name in fields}) for frame in frames]


def _feature_rows(server: LiveServer, episode_id: str) -> list[FeatureRow]:
    with server.database.session() as session:
        row_id = session.scalars(select(Episode.id).where(Episode.public_id == episode_id)).one()
        steps = session.scalars(
            select(StepFeatures).where(StepFeatures.episode_id == row_id).order_by(StepFeatures.step_index)
        )
        fields = FeatureRow.__dataclass_fields__
        return [FeatureRow(**{name: getattr(step, name) for name in fields}) for step in steps]


def test_each_participant_drives_the_scenarios_of_their_latin_square_row(
    tmp_path: Path, database_url: str, dev_model_dir: Path
):
    """Two participants take the two rows of the square (seeds 3, 4 and 4, 3); what the server drove over the
    socket is, frame for frame, the scenario of that position's seed."""
    server = _server(tmp_path, database_url, dev_model_dir, ORDERED)
    server.start()
    try:
        protocol = parse_protocol(ORDERED).protocol
        finish = socket_finisher(server.ws_url)
        for index in range(2):
            with httpx.Client(base_url=server.url, timeout=30) as client:
                walk = walk_participant(client, "ordered", {}, finish, protocol, random.Random(index))
            assert walk.final_state["status"] == "completed"
        with server.database.session() as session:
            participants = session.scalars(select(Participant).order_by(Participant.id)).all()
            assert [p.scenario_order_index for p in participants] == [0, 1]
            drives = []
            for participant in participants:
                episodes = session.scalars(
                    select(Episode).where(Episode.participant_id == participant.id).order_by(Episode.episode_index)
                ).all()
                expected = ordered_seeds([3, 4], "latin_square", participant.scenario_order_index, 0)
                assert [(e.seed, e.scenario_index) for e in episodes] == [(s, [3, 4].index(s)) for s in expected]
                assert all(e.status.value == "completed" for e in episodes)
                drives += [(e.public_id, e.id, seed) for e, seed in zip(episodes, expected, strict=True)]
        assert [seed for *_, seed in drives] == [3, 4, 4, 3]
        offline = {}
        for public_id, row_id, seed in drives:
            spec = EpisodeSpec(
                seed=seed,
                stream_key=row_id,
                duration_s=2,
                method="random",
                parameter=0.0,
                beta=10.0,
                repeat_rule="exclude",
                hypotheses_seed=1,
                hypotheses_count=10,
                render=False,
            )
            _, _, steps = drive_offline(spec, load_network(dev_model_dir))
            offline[seed] = [row for step in steps for row in step.rows]
            assert _frame_rows(server, public_id) == offline[seed]
        assert offline[3] != offline[4]  # the two scenarios are told apart by their kinematics
    finally:
        server.stop()


def test_sigkill_mid_episode_resumes_without_losing_an_acknowledged_answer(
    tmp_path: Path, database_url: str, dev_model_dir: Path
):
    server = _server(tmp_path, database_url, dev_model_dir, ONE_EPISODE, INTERJECT_EPISODE_LEASE_S="2")
    server.start()
    try:
        token, page = _enter(server, "resume")
        episode_id = page["episode_id"]
        killed = threading.Event()

        def kill_at_step_four(step: int, index: int) -> None:
            if step == 4 and index == 7 and not killed.is_set():
                killed.set()
                server.kill()

        before = drive(server.ws_url, episode_id, token, on_live_frame=kill_at_step_four)
        assert killed.is_set() and before.end is None
        acknowledged = Counter((episode_id, ack["query_id"], ack["side"]) for ack in before.acks)
        server.start()
        after = _drive_until_leased(server, episode_id, token)
        assert after.hello["resumed"] and after.hello["step"] >= 4
        assert after.end["status"] == "completed"
        stored = _stored_answers(server)
        assert not acknowledged - stored  # every acknowledged answer survived the kill
        assert set(stored.values()) == {1}
        assert sum(stored.values()) == len({a["query_id"] for a in before.answers + after.answers})

        with server.database.session() as session:
            row = session.scalars(select(Episode).where(Episode.public_id == episode_id)).one()
            spec = EpisodeSpec(
                seed=row.seed,
                stream_key=row.id,
                duration_s=row.duration_s,
                method=row.method,
                parameter=row.parameters["p"],
                beta=row.beta,
                repeat_rule=row.repeat_rule,
                hypotheses_seed=row.hypotheses_seed,
                hypotheses_count=row.hypotheses_count,
                render=False,
            )
            assert row.attempts == 2
        _, _, uninterrupted = drive_offline(spec, load_network(dev_model_dir))
        assert _frame_rows(server, episode_id) == [row for step in uninterrupted for row in step.rows]
        assert _feature_rows(server, episode_id) == [step.features for step in uninterrupted]  # once per step
    finally:
        server.stop()


def _drive_until_leased(server: LiveServer, episode_id: str, token: str) -> Drive:
    """Reconnect until the dead process's lease has expired (4409 episode_busy until then)."""
    deadline = time.monotonic() + 30
    while True:
        result = drive(server.ws_url, episode_id, token)
        if result.close_code != 4409 or time.monotonic() > deadline:
            return result
        assert result.close_reason.startswith("episode_busy")
        time.sleep(0.5)


def test_a_second_connection_takes_the_episode_over(drive_server: LiveServer):
    token, page = _enter(drive_server, "drive")
    with open_stream(drive_server.ws_url, page["episode_id"], token) as first:
        assert json.loads(first.recv(timeout=30))["type"] == "hello"
        second = drive(drive_server.ws_url, page["episode_id"], token)
        assert second.end["status"] == "completed"
        with pytest.raises(ConnectionClosed) as closed:
            _drain(first)
    assert closed.value.rcvd.code == 4409
    assert closed.value.rcvd.reason.startswith("episode_taken_over")


def _drain(ws: ClientConnection) -> None:
    while True:
        ws.recv(timeout=30)
