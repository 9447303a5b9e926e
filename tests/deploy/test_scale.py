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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from backend.server.db.engine import Database
from backend.server.episodes.lease import database_now
from backend.server.protocol import parse_protocol
from backend.server.settings import PROJECT_ROOT
from tests.deploy.failover import check_failover, running_leases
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


def _pid(owner: str) -> int:
    """The process id in a lease owner (host:pid:random)."""
    return int(owner.split(":")[1])


def _kill_the_busiest(servers: list[LiveServer], database: Database, timeout_s: float = 120) -> tuple:
    """Wait until one instance runs at least two episodes, SIGKILL it.

    Returns the server, the kill's time (``time.monotonic()`` and the database's clock) and its episodes.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        held = running_leases(database)
        for server in servers:
            episodes = set().union(*(rows for owner, rows in held.items() if _pid(owner) == server.process.pid))
            if len(episodes) >= 2:
                with database.session() as session:
                    killed_at_db = database_now(session)
                killed_at = time.monotonic()
                server.kill()
                return server, killed_at, killed_at_db, episodes
        time.sleep(0.05)
    raise AssertionError("no instance ever ran two episodes at once")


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

        names = {victim.process.pid: "killed", survivor.process.pid: "survivor"}
        figures = check_failover(
            database,
            participants,
            PARTICIPANTS * 2,
            victim_rows,
            lambda owner: names.get(_pid(owner), owner),
            "killed",
            "survivor",
            killed_at,
            killed_at_db,
        )

        # requests alternated between the instances (no sticky sessions) before the kill
        upstreams = {line.split()[1].rstrip(",") for line in (proxy.folder / "access.log").read_text().splitlines()}
        assert {f"127.0.0.1:{server.port}" for server in servers} <= upstreams

        figures = {"instances": INSTANCES, "lease_s": LEASE_S, **figures}
        out = PROJECT_ROOT / "var" / "scale"
        out.mkdir(parents=True, exist_ok=True)
        (out / "scale_test.json").write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
        print("scale test:", json.dumps(figures))
    finally:
        proxy.stop()
        for server in servers:
            server.stop()
        database.dispose()
