"""docker-compose.yml, checked as data: services, images and build contexts, environment, ports, health
checks, volumes and start order; and the nginx template it mounts (placeholders, WebSocket upgrade).

These checks need no Docker engine, so ``make test`` runs them: the file is parsed and checked against the
code it deploys (settings names, the health route, the Dockerfile's port, the migration command).
``make image-test`` (tests/deploy/test_image.py) also has Compose validate the file and run it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from backend.server.settings import PROJECT_ROOT, Settings
from tests.deploy.proxy import TEMPLATE, main_config, render_site

COMPOSE = PROJECT_ROOT / "docker-compose.yml"
ENV_EXAMPLE = PROJECT_ROOT / "deploy" / "env.example"
REQUIRED = re.compile(r"\$\{(\w+):\?[^}]*\}")
SUBSTITUTED = re.compile(r"\$\{(\w+)(?::?[-?][^}]*)?\}")


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load(COMPOSE.read_text(encoding="utf-8"))


def _environment(service: dict[str, Any]) -> dict[str, str]:
    env = service.get("environment", {})
    if isinstance(env, list):
        return dict(item.split("=", 1) for item in env)
    return {key: str(value) for key, value in env.items()}


def test_the_services_and_what_each_is_built_from(compose: dict[str, Any]):
    # no top-level `name:`: Compose v1 (Debian's docker-compose) refuses it; COMPOSE_PROJECT_NAME names the project
    assert set(compose) == {"x-interject-environment", "services", "volumes"}
    assert "COMPOSE_PROJECT_NAME=interject" in ENV_EXAMPLE.read_text().splitlines()
    services = compose["services"]
    assert set(services) == {"db", "migrate", "app", "proxy"}
    assert services["db"]["image"].startswith("postgres:")
    assert services["proxy"]["image"].startswith("nginx:")
    for name in ("migrate", "app"):
        build = services[name]["build"]
        assert (PROJECT_ROOT / build["context"] / build["dockerfile"]).is_file()
    assert services["migrate"]["image"] == services["app"]["image"]  # built once, run twice
    assert services["migrate"]["command"] == ["interject", "db", "upgrade"]
    assert services["migrate"]["restart"] == "no"
    assert services["app"]["command"] == ["interject", "serve"]
    assert services["proxy"]["profiles"] == ["proxy"]


def test_the_start_order_waits_for_a_healthy_database_and_finished_migrations(compose: dict[str, Any]):
    services = compose["services"]
    assert services["migrate"]["depends_on"] == {"db": {"condition": "service_healthy"}}
    assert services["app"]["depends_on"] == {
        "db": {"condition": "service_healthy"},
        "migrate": {"condition": "service_completed_successfully"},
    }
    assert services["proxy"]["depends_on"] == {"app": {"condition": "service_healthy"}}


def test_health_checks_probe_the_database_and_the_servers_health_route(compose: dict[str, Any]):
    services = compose["services"]
    db_check = services["db"]["healthcheck"]
    assert db_check["test"][0] == "CMD-SHELL" and "pg_isready" in db_check["test"][1]
    user, database = services["db"]["environment"]["POSTGRES_USER"], services["db"]["environment"]["POSTGRES_DB"]
    assert f"-U {user}" in db_check["test"][1] and f"-d {database}" in db_check["test"][1]
    app_check = services["app"]["healthcheck"]
    assert app_check["test"][0] == "CMD"
    assert "http://127.0.0.1:8000/api/v1/health" in " ".join(app_check["test"])
    for check in (db_check, app_check):
        assert {"interval", "timeout", "retries", "start_period"} <= set(check)


def test_the_database_keeps_its_data_in_a_named_volume(compose: dict[str, Any]):
    mounts = compose["services"]["db"]["volumes"]
    assert mounts == ["pgdata:/var/lib/postgresql/data"]
    assert "pgdata" in compose["volumes"]


def test_the_app_environment_names_real_settings_and_reaches_the_database(compose: dict[str, Any]):
    services = compose["services"]
    app_env, migrate_env = _environment(services["app"]), _environment(services["migrate"])
    assert app_env == migrate_env  # the migration step sees the database the app uses
    fields = {f"INTERJECT_{name.upper()}" for name in Settings.model_fields}
    assert set(app_env) <= fields, set(app_env) - fields
    assert {"INTERJECT_DATABASE_URL", "INTERJECT_ADMIN_TOKEN", "INTERJECT_PUBLIC_URL"} <= set(app_env)
    db_env = services["db"]["environment"]
    url = app_env["INTERJECT_DATABASE_URL"]
    assert url.startswith(f"postgresql://{db_env['POSTGRES_USER']}:") and url.endswith(
        f"@db:5432/{db_env['POSTGRES_DB']}"
    )
    assert REQUIRED.findall(url) == REQUIRED.findall(db_env["POSTGRES_PASSWORD"]) == ["POSTGRES_PASSWORD"]
    assert app_env["INTERJECT_PROTOCOL_PATH"].startswith("/app/study_protocols/")
    default_protocol = re.search(r":-([\w.]+)\}", app_env["INTERJECT_PROTOCOL_PATH"]).group(1)
    assert (PROJECT_ROOT / "study_protocols" / default_protocol).is_file()


def test_every_variable_the_file_substitutes_is_in_the_example_environment(compose: dict[str, Any]):
    documented = {line.split("=", 1)[0] for line in ENV_EXAMPLE.read_text().splitlines() if "=" in line}
    documented |= {
        name.strip("# ") for line in ENV_EXAMPLE.read_text().splitlines() for name in re.findall(r"\w+=", line)
    }
    text = COMPOSE.read_text(encoding="utf-8")
    required = set(REQUIRED.findall(text))
    assert required == {"POSTGRES_PASSWORD", "INTERJECT_ADMIN_TOKEN", "INTERJECT_PUBLIC_URL"}
    optional = set(SUBSTITUTED.findall(text)) - required - {"INTERJECT_IMAGE_TAG", "INTERJECT_APP_PORTS"}
    assert required | optional <= documented


def test_ports_match_the_image_and_the_proxy_listens_where_it_is_published(compose: dict[str, Any]):
    services = compose["services"]
    dockerfile = (PROJECT_ROOT / "Dockerfile").read_text(encoding="utf-8")
    assert re.search(r"^EXPOSE 8000$", dockerfile, re.MULTILINE) and "INTERJECT_PORT=8000" in dockerfile
    (app_port,) = services["app"]["ports"]
    assert app_port.startswith("127.0.0.1:") and app_port.endswith(":8000")  # loopback only: the proxy faces out
    proxy_env = _environment(services["proxy"])
    (proxy_port,) = services["proxy"]["ports"]
    assert proxy_port.endswith(":" + proxy_env["INTERJECT_LISTEN"])
    assert proxy_env["INTERJECT_UPSTREAM_SERVERS"].startswith("server app:8000")
    (mount,) = services["proxy"]["volumes"]
    source, target, mode = mount.split(":")
    assert (PROJECT_ROOT / source).resolve() == TEMPLATE and mode == "ro"
    assert target.startswith("/etc/nginx/templates/") and target.endswith(".conf.template")


def test_the_proxy_template_fills_only_its_own_placeholders_and_upgrades_websockets(compose: dict[str, Any]):
    text = TEMPLATE.read_text(encoding="utf-8")
    assert set(re.findall(r"\$\{(\w+)\}", text)) == set(_environment(compose["services"]["proxy"]))
    rendered = render_site(["127.0.0.1:9001", "127.0.0.1:9002"], "127.0.0.1:9000")
    assert "${" not in rendered
    assert "proxy_set_header Upgrade $http_upgrade;" in rendered
    assert "proxy_set_header Connection $connection_upgrade;" in rendered
    assert "proxy_http_version 1.1;" in rendered
    directives = [line.split("#")[0].strip() for line in rendered.splitlines()]
    assert not [d for d in directives if d.startswith(("ip_hash", "hash ", "sticky"))]  # no sticky sessions


@pytest.mark.skipif(shutil.which("nginx") is None, reason="nginx is not installed (apt-get install -y nginx)")
def test_nginx_accepts_the_rendered_template(tmp_path: Path):
    site = tmp_path / "interject.conf"
    site.write_text(render_site(["127.0.0.1:9001", "127.0.0.1:9002"], "127.0.0.1:9000"), encoding="utf-8")
    config = tmp_path / "nginx.conf"
    config.write_text(main_config(tmp_path, site), encoding="utf-8")
    check = subprocess.run(["nginx", "-t", "-p", str(tmp_path), "-c", str(config)], capture_output=True, timeout=30)
    assert check.returncode == 0, check.stderr.decode()
