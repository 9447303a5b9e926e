"""The container image, built and run (marker ``image``; skipped unless INTERJECT_IMAGE=1: ``make image-test``).

``make image-test`` starts a Docker engine (deploy/image/engine.sh), builds the local base images from
Debian packages (deploy/image/build_bases.sh) and the Dockerfile on them (tests/deploy/image.py), then
runs these tests:

- the image: unprivileged, read-only code, a health check, no compilers, Node.js or package caches, none
  of the build's secrets, and a size bound that a CUDA build of torch would break;
- one container against the local PostgreSQL: ``interject db upgrade`` as its one-shot step, then
  ``interject serve`` (healthy by its own HEALTHCHECK) drives a simulated participant through a study;
- docker-compose.yml by Compose (Debian's docker-compose): ``config`` accepts it and its required
  variables are enforced; then the whole file runs (db, migrate, two app instances, the nginx proxy) with
  the local PostgreSQL and nginx images in place of the official ones, 4 participants go through the
  proxy, and once one app container runs two episodes it gets ``docker kill -s KILL``: every participant
  completes on the other, every acknowledged answer is stored once (tests/deploy/failover.py). Figures go
  to ``var/image/compose_kill.json`` and standard output.

Containers and compose projects get unique names, ports are free loopback ports, databases throw-away.
"""

from __future__ import annotations

import json
import os
import random
import secrets
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from backend.server.db.engine import Database
from backend.server.db.migrate import head_revision
from backend.server.episodes.lease import database_now
from backend.server.protocol import parse_protocol
from backend.server.settings import PROJECT_ROOT
from tests.deploy.failover import check_failover, check_stored, running_leases
from tests.deploy.image import FIGURES, IMAGE, NGINX_BASE, POSTGRES_BASE, docker, engine_answers, image_exists
from tests.deploy.participants import run_participant
from tests.protocols import FINAL_SURVEY, small_protocol
from tests.server.conftest import ADMIN_TOKEN

pytestmark = [pytest.mark.slow, pytest.mark.image]

SLUG = "imagetest"
STUDY = small_protocol(
    SLUG,
    ["{id: cond_alpha, method: evoi, c: 0.001}", "{id: cond_beta, method: random, p: 0.4}"],
    "{per_condition: 1, duration_s: 6, seeds: [3], countdown_s: 0}",
    FINAL_SURVEY + "hypotheses: {count: 40, seed: 5}\n",
)
PROTOCOL_IN_IMAGE = "/app/study_protocols/image_test.yaml"
PARTICIPANTS = 4
LEASE_S = 3
# The CPU image measured 1.9 GB (torch 0.75 GB of it); torch's CUDA build alone is several GB more.
IMAGE_MB_LIMIT = 2600


@pytest.fixture(scope="module")
def image() -> str:
    if not engine_answers():
        pytest.fail("no Docker engine answers at DOCKER_HOST: run `make image-test` (deploy/image/engine.sh)")
    if not image_exists(IMAGE):
        pytest.fail(f"no {IMAGE}: run `make image-test` (python -m tests.deploy.image build)")
    return IMAGE


@pytest.fixture
def protocol_file(tmp_path: Path) -> Path:
    path = tmp_path / "image_test.yaml"
    path.write_text(STUDY, encoding="utf-8")
    path.chmod(0o644)  # read by the container's unprivileged user
    return path


def _container_env(env: dict[str, str]) -> list[str]:
    return [option for name, value in env.items() for option in ("-e", f"{name}={value}")]


def _logs(container: str) -> str:
    result = docker("logs", "--tail", "60", container, check=False)
    return result.stdout + result.stderr


def _wait_healthy(container: str, timeout_s: float = 240) -> float:
    """Seconds until Docker's own health check (the image's HEALTHCHECK) says healthy."""
    started = time.monotonic()
    while time.monotonic() - started < timeout_s:
        state = json.loads(docker("inspect", "--format", "{{json .State}}", container).stdout)
        if not state["Running"]:
            raise AssertionError(f"{container} exited {state['ExitCode']}:\n{_logs(container)}")
        if state.get("Health", {}).get("Status") == "healthy":
            return time.monotonic() - started
        time.sleep(1)
    raise AssertionError(f"{container} not healthy within {timeout_s} s:\n{_logs(container)}")


SAFETY_PROBE = r"""
echo "uid=$(id -u)"
for tool in gcc cc g++ c++ make node npm npx git; do
  command -v "$tool" >/dev/null 2>&1 && echo "tool=$tool"
done
for path in /root/.cache /app/.cache /root/.npm /app/.npm /app/frontend/node_modules /etc/pip.conf /root/.npmrc \
    /app/tests /app/var/interject.sqlite3 /app/models/checkpoints /app/.env; do
  [ -e "$path" ] && echo "present=$path"
done
find / -xdev -type d -name node_modules 2>/dev/null | sed 's/^/present=/'
find /run/secrets -mindepth 1 2>/dev/null | sed 's/^/present=/'  # BuildKit leaves the empty mount point
for path in /app/frontend/dist/index.html /app/models/pretrained/driving/manifest.json \
    /app/study_protocols/demo.yaml; do
  [ -f "$path" ] || echo "missing=$path"
done
touch /app/backend/probe 2>/dev/null && echo "writable=/app/backend"
touch /app/probe 2>/dev/null && echo "writable=/app"
touch /app/var/probe 2>/dev/null || echo "readonly=/app/var"
"""


def test_the_image_is_unprivileged_checked_and_carries_no_build_tools_caches_or_secrets(image: str):
    inspected = json.loads(docker("image", "inspect", image).stdout)[0]
    config = inspected["Config"]
    assert config["User"] == "interject"
    assert config["Cmd"] == ["interject", "serve"]
    check = config["Healthcheck"]
    assert check["Test"][0] == "CMD" and "/api/v1/health" in " ".join(check["Test"])
    assert check["Interval"] > 0 and check["Retries"] > 0
    assert inspected["Size"] / 1e6 < IMAGE_MB_LIMIT, f"image is {inspected['Size'] / 1e6:.0f} MB"

    probe = docker("run", "--rm", "--network", "none", "--entrypoint", "sh", image, "-c", SAFETY_PROBE)
    findings = [line for line in probe.stdout.splitlines() if line]
    assert findings == ["uid=10001"], findings
    torch = docker("run", "--rm", "--network", "none", image, "python", "-c", "import torch; print(torch.__version__)")
    assert torch.stdout.strip().endswith("+cpu")


def test_one_container_migrates_the_local_database_and_serves_a_participant(
    image: str, postgres_url: str, protocol_file: Path
):
    port = _listen_ports(1)
    env = {
        "INTERJECT_DATABASE_URL": postgres_url,
        "INTERJECT_HOST": "127.0.0.1",
        "INTERJECT_PORT": str(port),
        "INTERJECT_PUBLIC_URL": f"http://127.0.0.1:{port}",
        "INTERJECT_ADMIN_TOKEN": ADMIN_TOKEN,
        "INTERJECT_PROTOCOL_PATH": PROTOCOL_IN_IMAGE,
        "INTERJECT_EPISODE_WORKERS": "1",
    }
    run = ["run", "--network", "host", *_container_env(env), "-v", f"{protocol_file}:{PROTOCOL_IN_IMAGE}:ro"]
    upgrade = docker(*run, "--rm", image, "interject", "db", "upgrade", timeout=180, check=False)
    assert upgrade.returncode == 0 and f"to {head_revision()}" in upgrade.stdout, upgrade.stdout + upgrade.stderr
    current = docker(*run, "--rm", image, "interject", "db", "current", timeout=180, check=False)
    assert current.returncode == 0 and f"revision {head_revision()}" in current.stdout

    name = f"interject-image-test-{secrets.token_hex(4)}"
    database = Database(postgres_url)
    try:
        docker(*run, "-d", "--name", name, image)
        healthy_after = _wait_healthy(name)
        protocol = parse_protocol(STUDY).protocol
        base = f"http://127.0.0.1:{port}"
        participant = run_participant(0, base, base.replace("http", "ws", 1), SLUG, protocol)
        answers = check_stored(database, [participant], episodes=2)
        figures = {"healthy_after_s": round(healthy_after, 1), "answers_acknowledged": answers}
        FIGURES.mkdir(parents=True, exist_ok=True)
        (FIGURES / "single_container.json").write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
        print("one container:", json.dumps(figures))
    except BaseException:
        print(_logs(name))
        raise
    finally:
        docker("rm", "-f", name, check=False)
        database.dispose()


# --- docker-compose.yml ------------------------------------------------------------------------------------


def _compose_binary() -> list[str]:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return ["docker", "compose"]


def _compose(project: str, env: dict[str, str], *args: str, files: list[Path] | None = None, timeout: float = 300):
    files = files or [PROJECT_ROOT / "docker-compose.yml"]
    command = [*_compose_binary(), "--project-name", project, "--project-directory", str(PROJECT_ROOT)]
    for file in files:
        command += ["-f", str(file)]
    # the variables compose substitutes come from here only, not from a developer's .env
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("INTERJECT_", "POSTGRES_", "COMPOSE_"))}
    return subprocess.run(
        [*command, *args], capture_output=True, text=True, timeout=timeout, env={**clean, **env}, cwd=PROJECT_ROOT
    )


REQUIRED = {
    "POSTGRES_PASSWORD": "pw-" + secrets.token_hex(8),
    "INTERJECT_ADMIN_TOKEN": ADMIN_TOKEN,
    "INTERJECT_PUBLIC_URL": "https://study.example.org",
}


def test_compose_accepts_the_file_and_enforces_its_required_settings(tmp_path: Path):
    empty_env = tmp_path / "empty.env"  # so that no .env of the checkout is read
    empty_env.write_text("", encoding="utf-8")
    project = f"interject-config-{secrets.token_hex(3)}"
    rendered = _compose(project, REQUIRED, "--env-file", str(empty_env), "config", timeout=60)
    assert rendered.returncode == 0, rendered.stderr
    config = yaml.safe_load(rendered.stdout)
    assert set(config["services"]) == {"db", "migrate", "app", "proxy"}
    app = config["services"]["app"]
    assert app["depends_on"]["migrate"] == {"condition": "service_completed_successfully"}
    assert app["environment"]["INTERJECT_DATABASE_URL"].endswith("@db:5432/interject")
    assert REQUIRED["POSTGRES_PASSWORD"] in app["environment"]["INTERJECT_DATABASE_URL"]
    assert config["services"]["proxy"]["environment"]["INTERJECT_UPSTREAM_SERVERS"].startswith("server app:8000")
    for missing in REQUIRED:
        env = {k: v for k, v in REQUIRED.items() if k != missing}
        refused = _compose(project, env, "--env-file", str(empty_env), "config", timeout=60)
        assert refused.returncode != 0 and f"set {missing}" in refused.stderr, (missing, refused.stderr)


def _listen_ports(count: int) -> int:
    """The first of ``count`` consecutive ports free on every interface, below the ephemeral range.

    Docker publishes them some 40 s later (the proxy's on 0.0.0.0); an ephemeral port (what binding port 0
    gives) may be some outgoing connection's by then.
    """
    try:
        low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768
    rng = random.Random()
    for _ in range(200):
        first = rng.randrange(20000, low - count)
        try:
            for port in range(first, first + count):
                with socket.socket() as probe:
                    probe.bind(("0.0.0.0", port))
        except OSError:
            continue
        return first
    raise RuntimeError(f"no {count} consecutive free ports")


@pytest.fixture
def compose_stack(image: str, tmp_path: Path, protocol_file: Path) -> Iterator[dict]:
    """docker-compose.yml with the local db and proxy images, the test study, two app instances, started."""
    project = f"interject-it-{secrets.token_hex(3)}"
    empty_env = tmp_path / "empty.env"  # so that no .env of the checkout is read
    empty_env.write_text("", encoding="utf-8")
    override = tmp_path / "compose.local.yml"
    files = [PROJECT_ROOT / "docker-compose.yml", override]
    stack: dict = {"project": project}

    def compose(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
        return _compose(project, stack["env"], "--env-file", str(empty_env), *args, files=files, timeout=timeout)

    stack["compose"] = compose
    try:
        for _ in range(3):  # a port taken between the choice and the start: choose again
            db_port, http_port, app_port = _listen_ports(1), _listen_ports(1), _listen_ports(2)
            mount = f"{protocol_file}:{PROTOCOL_IN_IMAGE}:ro"
            services = {
                # Debian-package stand-ins for the official images (deploy/image/build_bases.sh)
                "db": {"image": POSTGRES_BASE, "ports": [f"127.0.0.1:{db_port}:5432"]},
                "proxy": {"image": NGINX_BASE},
                "migrate": {"volumes": [mount]},
                "app": {"volumes": [mount]},
            }
            override.write_text(yaml.safe_dump({"services": services}), encoding="utf-8")
            stack["env"] = {
                **REQUIRED,
                "INTERJECT_PUBLIC_URL": f"http://127.0.0.1:{http_port}",
                "INTERJECT_ALLOW_INSECURE_HTTP": "true",
                "INTERJECT_IMAGE_TAG": image.split(":", 1)[1],
                "INTERJECT_PROTOCOL": Path(PROTOCOL_IN_IMAGE).name,
                "INTERJECT_EPISODE_WORKERS": "1",
                "INTERJECT_EPISODE_LEASE_S": str(LEASE_S),
                "INTERJECT_HTTP_PORT": str(http_port),
                "INTERJECT_APP_PORTS": f"{app_port}-{app_port + 1}",
            }
            stack.update(http_port=http_port, db_port=db_port)
            started = time.monotonic()
            up = compose("--profile", "proxy", "up", "-d", "--no-build", "--scale", "app=2", timeout=600)
            stack.update(up=up, up_s=round(time.monotonic() - started, 1))
            if up.returncode == 0 or "address already in use" not in up.stderr:
                break
            compose("--profile", "proxy", "down", "--volumes", "--remove-orphans", "--timeout", "5", timeout=180)
        yield stack
    finally:
        compose("--profile", "proxy", "down", "--volumes", "--remove-orphans", "--timeout", "5", timeout=180)


def test_the_compose_stack_survives_a_killed_app_container(compose_stack: dict):
    up, compose = compose_stack["up"], compose_stack["compose"]
    if up.returncode != 0:
        logs = compose("--profile", "proxy", "logs", "--no-color", "--tail", "40", timeout=60)
        pytest.fail(f"compose up failed:\n{up.stdout}{up.stderr}\n{logs.stdout[-8000:]}")
    ids = compose("ps", "-q", "app", timeout=60).stdout.split()
    assert len(ids) == 2, compose("ps", timeout=60).stdout
    states = {cid: json.loads(docker("inspect", "--format", "{{json .State}}", cid).stdout) for cid in ids}
    assert {s["Health"]["Status"] for s in states.values()} == {"healthy"}
    migrate = compose("ps", "-q", "migrate", timeout=60).stdout.split()
    (migrate_state,) = [json.loads(docker("inspect", "--format", "{{json .State}}", c).stdout) for c in migrate]
    assert not migrate_state["Running"] and migrate_state["ExitCode"] == 0

    # A lease owner is host:pid:random; a container's host name is its id's first 12 characters.
    names = {cid[:12]: f"app-{index + 1}" for index, cid in enumerate(ids)}

    def instance_of(owner: str) -> str:
        return names.get(owner.split(":")[0], owner)

    env = compose_stack["env"]
    url = f"postgresql+psycopg://interject:{env['POSTGRES_PASSWORD']}@127.0.0.1:{compose_stack['db_port']}/interject"
    database = Database(url)
    proxy = f"http://127.0.0.1:{compose_stack['http_port']}"
    protocol = parse_protocol(STUDY).protocol
    try:
        with ThreadPoolExecutor(max_workers=PARTICIPANTS) as pool:
            futures = []
            for index in range(PARTICIPANTS):
                ws = proxy.replace("http", "ws", 1)
                futures.append(pool.submit(run_participant, index, proxy, ws, SLUG, protocol))
                time.sleep(0.3)
            deadline = time.monotonic() + 180
            victim = None
            while victim is None and time.monotonic() < deadline:
                by_instance: dict[str, set[int]] = {}
                for owner, rows in running_leases(database).items():
                    by_instance.setdefault(instance_of(owner), set()).update(rows)
                for cid in ids:
                    if len(by_instance.get(names[cid[:12]], set())) >= 2:
                        with database.session() as session:
                            killed_at_db = database_now(session)
                        killed_at = time.monotonic()
                        docker("kill", "-s", "KILL", cid)
                        victim, victim_rows = cid, by_instance[names[cid[:12]]]
                        break
                else:
                    time.sleep(0.05)
            assert victim is not None, "no app container ever ran two episodes at once"
            participants = [future.result(timeout=300) for future in futures]
        survivor = next(cid for cid in ids if cid != victim)
        killed = json.loads(docker("inspect", "--format", "{{json .State}}", victim).stdout)
        assert killed["ExitCode"] == 137 and not killed["Running"]  # SIGKILLed, and not restarted under us
        figures = check_failover(
            database,
            participants,
            PARTICIPANTS * 2,
            victim_rows,
            instance_of,
            names[victim[:12]],
            names[survivor[:12]],
            killed_at,
            killed_at_db,
        )
        # both containers drove episodes: nginx spread the sockets over them (no sticky sessions)
        assert set(figures["instances_that_held_leases"]) == set(names.values())
        figures = {"compose_up_s": compose_stack["up_s"], "lease_s": LEASE_S, **figures}
        FIGURES.mkdir(parents=True, exist_ok=True)
        (FIGURES / "compose_kill.json").write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
        print("compose kill:", json.dumps(figures))
    except BaseException:
        logs = compose("--profile", "proxy", "logs", "--no-color", "--tail", "40", timeout=60)
        print(logs.stdout[-8000:], logs.stderr[-2000:])
        raise
    finally:
        database.dispose()
