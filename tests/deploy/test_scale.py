"""Scale test: participants through nginx over two server instances on one PostgreSQL; one instance SIGKILLed.

The instances share nothing but the database; nginx spreads requests and sockets round-robin (no sticky
sessions). Once one instance runs at least two episodes it is killed with SIGKILL. Then every participant
still completes, every acknowledged answer is stored exactly once, the lease history shows no two owners
of an episode at once, and the killed instance's participants resumed on the other one: their delays (kill
to the survivor's claim, by the database's clock, and to the first live frame the participant saw again)
go to ``var/scale/scale_test.json`` and standard output.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from sqlalchemy import func, select

from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.models import Decision, Episode, EpisodeStatus, Participant, Query, QueryStatus, SurveyAnswer
from backend.server.episodes.lease import database_now
from backend.server.protocol import parse_protocol
from backend.server.settings import PROJECT_ROOT
from tests.deploy.leases import lease_history, overlaps
from tests.deploy.participants import Participant as SimulatedParticipant
from tests.deploy.participants import run_participant
from tests.deploy.proxy import NginxProxy
from tests.protocols import FINAL_SURVEY, small_protocol
from tests.server.live import LiveServer, free_port

pytestmark = [pytest.mark.slow, pytest.mark.scale]

PARTICIPANTS = 4
INSTANCES = 2
LEASE_S = 3.0
SCALE_STUDY = small_protocol(
    "scale",
    ["{id: cond_alpha, method: evoi, c: 0.001}", "{id: cond_beta, method: random, p: 0.4}"],
    "{per_condition: 1, duration_s: 6, seeds: [3], countdown_s: 0}",
    FINAL_SURVEY + "hypotheses: {count: 40, seed: 5}\n",
)


def _leases_by_pid(database: Database) -> dict[int, set[int]]:
    """Running episodes by the pid of the process whose unexpired lease they are under."""
    with database.session() as session:
        rows = session.execute(
            select(Episode.id, Episode.lease_owner).where(
                Episode.status == EpisodeStatus.RUNNING, Episode.lease_expires_at > utcnow()
            )
        ).all()
    held: dict[int, set[int]] = {}
    for episode_id, owner in rows:
        if owner is not None:
            held.setdefault(_pid(owner), set()).add(episode_id)
    return held


def _pid(owner: str) -> int:
    """The process id in a lease owner (host:pid:random)."""
    return int(owner.split(":")[1])


def _kill_the_busiest(servers: list[LiveServer], database: Database, timeout_s: float = 120) -> tuple:
    """Wait until one instance runs at least two episodes, SIGKILL it.

    Returns the server, the kill's time (``time.monotonic()`` and the database's clock) and its episodes.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        held = _leases_by_pid(database)
        for server in servers:
            episodes = held.get(server.process.pid, set())
            if len(episodes) >= 2:
                with database.session() as session:
                    killed_at_db = database_now(session)
                killed_at = time.monotonic()
                server.kill()
                return server, killed_at, killed_at_db, episodes
        time.sleep(0.05)
    raise AssertionError("no instance ever ran two episodes at once")


def _public_ids(database: Database, row_ids: set[int]) -> dict[str, int]:
    with database.session() as session:
        rows = session.execute(select(Episode.public_id, Episode.id).where(Episode.id.in_(row_ids))).all()
    return dict(rows)


def _stored_answers(database: Database) -> Counter:
    with database.session() as session:
        rows = session.execute(
            select(Episode.public_id, Decision.step_index, Decision.sub_index, Query.chosen_side)
            .join(Query, Query.decision_id == Decision.id)
            .join(Episode, Episode.id == Decision.episode_id)
            .where(Query.status == QueryStatus.ANSWERED)
        ).all()
    return Counter((episode, f"q{step}-{sub}", side.value) for episode, step, sub, side in rows)


def _stored_items(database: Database) -> Counter:
    with database.session() as session:
        rows = session.execute(
            select(Participant.public_id, SurveyAnswer.page_id, SurveyAnswer.item_id, SurveyAnswer.value_number)
            .add_columns(SurveyAnswer.value_text)
            .join(Participant, Participant.id == SurveyAnswer.participant_id)
        ).all()
    return Counter((pid, page, item, number if number is not None else text) for pid, page, item, number, text in rows)


def test_participants_complete_when_one_of_two_instances_is_sigkilled(
    tmp_path: Path, postgres_url: str, dev_model_dir: Path
):
    protocol_file = tmp_path / "scale.yaml"
    protocol_file.write_text(SCALE_STUDY, encoding="utf-8")
    protocol = parse_protocol(SCALE_STUDY).protocol
    env = {"INTERJECT_EPISODE_LEASE_S": str(LEASE_S), "INTERJECT_EPISODE_WORKERS": "1"}
    servers = [
        LiveServer(protocol_file, postgres_url, tmp_path / f"var{i}", dev_model_dir, tmp_path / f"log{i}.txt", env=env)
        for i in range(INSTANCES)
    ]
    proxy = NginxProxy(tmp_path / "nginx", free_port(), [f"127.0.0.1:{server.port}" for server in servers])
    database = Database(postgres_url)
    try:
        for server in servers:
            server.start()
        proxy.start()
        with ThreadPoolExecutor(max_workers=PARTICIPANTS) as pool:
            futures = []
            for index in range(PARTICIPANTS):
                futures.append(pool.submit(run_participant, index, proxy.url, proxy.ws_url, "scale", protocol))
                time.sleep(0.3)
            victim, killed_at, killed_at_db, victim_rows = _kill_the_busiest(servers, database)
            participants: list[SimulatedParticipant] = [future.result(timeout=300) for future in futures]
        survivor = next(server for server in servers if server is not victim)

        # every participant completes, every survey item they sent is stored once
        assert [p.walk.final_state["status"] for p in participants] == ["completed"] * PARTICIPANTS
        sent_items = Counter(
            (p.walk.participant_id, page, item, value)
            for p in participants
            for page, answers in p.walk.answers.items()
            for item, value in answers.items()
        )
        assert _stored_items(database) == sent_items

        # every acknowledged answer is stored exactly once; nothing is stored that nobody sent
        connections = [c for p in participants for c in p.connections]
        acknowledged = {(c.episode_id, a["query_id"], a["side"]) for c in connections for a in c.result.acks}
        sent = {(c.episode_id, a["query_id"], a["side"]) for c in connections for a in c.result.answers}
        stored = _stored_answers(database)
        assert acknowledged, "no question was answered: the test proves nothing about answers"
        assert acknowledged <= set(stored) <= sent
        assert set(stored.values()) == {1}
        with database.session() as session:
            statuses = session.scalars(select(Episode.status)).all()
            assert set(statuses) == {EpisodeStatus.COMPLETED} and len(statuses) == PARTICIPANTS * 2
            unique = session.scalar(select(func.count(func.distinct(Query.decision_id))))
            assert unique == session.scalar(select(func.count()).select_from(Query))

        # no episode ever had two owners; the victim's episodes were claimed again by the survivor
        history = lease_history(database)
        assert overlaps(history) == []
        takeovers = []
        for row_id in victim_rows:
            held = [t for t in history if t.episode_id == row_id]
            assert _pid(held[-2].owner) == victim.process.pid and not held[-2].released  # cut by the kill
            assert _pid(held[-1].owner) == survivor.process.pid and held[-1].released  # resumed and finished
            assert held[-1].attempt > held[-2].attempt
            takeovers.append((held[-1].start - killed_at_db).total_seconds())

        # requests alternated between the instances (no sticky sessions) before the kill
        upstreams = {line.split()[1].rstrip(",") for line in (proxy.folder / "access.log").read_text().splitlines()}
        assert {f"127.0.0.1:{server.port}" for server in servers} <= upstreams

        delays = []
        for public_id in _public_ids(database, victim_rows):
            resumed = [c.first_frame_at for c in connections if c.episode_id == public_id and c.first_frame_at]
            resumed = [t for t in resumed if t > killed_at]
            assert resumed, f"episode {public_id} never drove again after the kill"
            delays.append(min(resumed) - killed_at)
        figures = {
            "participants": PARTICIPANTS,
            "instances": INSTANCES,
            "lease_s": LEASE_S,
            "episodes_on_killed_instance": len(victim_rows),
            "takeover_delays_s": sorted(round(d, 2) for d in takeovers),
            "resume_delays_s": sorted(round(d, 2) for d in delays),
            "reconnections": sum(len({c.episode_id for c in p.connections}) < len(p.connections) for p in participants),
            "answers_acknowledged": len(acknowledged),
            "lease_tenures": len(history),
            "overlapping_tenures": 0,
        }
        out = PROJECT_ROOT / "var" / "scale"
        out.mkdir(parents=True, exist_ok=True)
        (out / "scale_test.json").write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
        print("scale test:", json.dumps(figures))
    finally:
        proxy.stop()
        for server in servers:
            server.stop()
        database.dispose()
