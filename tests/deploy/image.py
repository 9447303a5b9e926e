"""Building the image on a machine without a container registry, and running containers of it.

``python -m tests.deploy.image build`` builds the Dockerfile against the local base images of
``deploy/image/build_bases.sh`` and writes its figures (build time, context and image size, layers) to
``var/image/build.json``. The build gets this machine's package-index configuration as BuildKit secrets,
made here from what pip and npm are configured with: the index and registry addresses, the CA bundle, and
the local wheel folders and file indexes pip uses, served on a loopback port for the length of the build
(a build cannot see the host's files). Nothing of it is written to the repository or stays in the image.

``make image-test`` runs this, then the ``image`` tests (tests/deploy/test_image.py), on a Docker engine
that ``deploy/image/engine.sh`` starts when none answers.
"""

from __future__ import annotations

import argparse
import contextlib
import http.server
import json
import os
import re
import shutil
import ssl
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import unquote, urlparse

from backend.server.settings import PROJECT_ROOT

IMAGE = os.environ.get("INTERJECT_TEST_IMAGE", "interject:image-test")
NODE_BASE = "interject-local/node:20-bookworm"
PYTHON_BASE = "interject-local/python:3.11-bookworm"
POSTGRES_BASE = "interject-local/postgres:15-bookworm"
NGINX_BASE = "interject-local/nginx:1.22-bookworm"
FIGURES = PROJECT_ROOT / "var" / "image"
SECRET_CA = "/run/secrets/ca-certificates.crt"


def docker_binary() -> str:
    """A docker CLI that builds with BuildKit: ``docker`` with buildx, else Debian's (its client has BuildKit)."""
    configured = os.environ.get("DOCKER")
    if configured:
        return configured
    buildx = subprocess.run(["docker", "buildx", "version"], capture_output=True)
    if buildx.returncode == 0 or not Path("/usr/bin/docker").exists():
        return "docker"
    return "/usr/bin/docker"


def docker(*args: str, timeout: float = 120, check: bool = True, **kwargs) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(
        [docker_binary(), *args], capture_output=True, text=True, timeout=timeout, check=False, **kwargs
    )
    if check and result.returncode != 0:
        raise RuntimeError(f"docker {' '.join(args)} exited {result.returncode}:\n{result.stdout}{result.stderr}")
    return result


def engine_answers() -> bool:
    try:
        return docker("version", "--format", "{{.Server.Version}}", timeout=15, check=False).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def image_exists(tag: str) -> bool:
    return docker("image", "inspect", tag, check=False).returncode == 0


# --- this machine's package-index configuration, as the build's secrets ---------------------------------


class LocalFolders:
    """Local folders served read-only over HTTP on a loopback port (one URL prefix per folder)."""

    def __init__(self) -> None:
        self.folders: list[Path] = []
        self.server: http.server.ThreadingHTTPServer | None = None

    def url(self, folder: Path) -> str:
        """Where ``folder`` will be served; call before :meth:`start`."""
        if folder not in self.folders:
            self.folders.append(folder)
        return f"http://127.0.0.1:{{port}}/{self.folders.index(folder)}/"

    def start(self) -> int:
        folders = self.folders

        class Handler(http.server.SimpleHTTPRequestHandler):
            def translate_path(self, path: str) -> str:
                index, _, rest = path.lstrip("/").partition("/")
                if not index.isdigit() or int(index) >= len(folders):
                    return "/nonexistent"
                return str(folders[int(index)] / unquote(rest.split("?")[0]))

            def log_message(self, format: str, *args: object) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()
        return self.server.server_address[1]

    def stop(self) -> None:
        if self.server is not None:
            self.server.shutdown()
            self.server.server_close()


def _pip_config() -> dict[str, str]:
    """pip's effective settings from its configuration files and PIP_* variables (``pip config list``)."""
    listed = subprocess.run(
        [sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True, check=True
    ).stdout
    settings: dict[str, str] = {}
    for line in listed.splitlines():
        key, _, value = line.partition("=")
        section, _, name = key.rpartition(".")
        if section in {"global", ":env:", "install"} and value:
            settings[name] = value.strip("'\"")
    return settings


def _default_index() -> str:
    from pip._internal.models.index import PyPI  # pip's own default index, when none is configured

    return PyPI.simple_url


def _reachable(location: str, served: LocalFolders, index: bool) -> str | None:
    """An index or find-links location as the build sees it: local folders served, others unchanged.

    A file index is served from its parent folder: its pages link to files beside it (``../../files/``).
    """
    if location.startswith("file://"):
        path = Path(unquote(urlparse(location).path))
    elif "://" not in location:
        path = Path(location)
    else:
        return location
    if not path.is_dir():
        return None
    return served.url(path.parent) + f"{path.name}/" if index else served.url(path)


def pip_conf(served: LocalFolders) -> tuple[str, str]:
    """(pip.conf for the build, the index URL the torch step uses); ``{port}`` left to fill in."""
    settings = _pip_config()
    index = settings.get("index-url") or _default_index()
    extras = [url for item in settings.get("extra-index-url", "").split() if (url := _reachable(item, served, True))]
    links = [url for item in settings.get("find-links", "").split() if (url := _reachable(item, served, False))]
    lines = ["[global]", f"index-url = {index}", f"cert = {SECRET_CA}"]
    if extras:
        lines.append("extra-index-url = " + " ".join(extras))
    if links:
        lines.append("find-links = " + " ".join(links))
    if "timeout" in settings or "default-timeout" in settings:
        lines.append(f"timeout = {settings.get('timeout') or settings['default-timeout']}")
    return "\n".join(lines) + "\n", index


def npmrc() -> str:
    registry = subprocess.run(["npm", "config", "get", "registry"], capture_output=True, text=True, check=True)
    return f"registry={registry.stdout.strip()}\ncafile={SECRET_CA}\n"


def ca_bundle() -> Path:
    """The CA bundle pip trusts here (PIP_CERT / pip.conf ``cert``), else OpenSSL's default file."""
    configured = _pip_config().get("cert")
    if configured and Path(configured).is_file():
        return Path(configured)
    return Path(ssl.get_default_verify_paths().openssl_cafile)


# --- the build ----------------------------------------------------------------------------------------------


def _size_mb(text: str) -> float:
    number, unit = re.fullmatch(r"([\d.]+)\s*([kKMG]?B)", text.strip()).groups()
    return float(number) * {"B": 1e-6, "kB": 1e-3, "KB": 1e-3, "MB": 1.0, "GB": 1e3}[unit]


@contextlib.contextmanager
def build_secrets() -> Iterator[tuple[list[str], str]]:
    """``--secret`` options and the torch index URL, valid while the context is open."""
    served = LocalFolders()
    conf, torch_index = pip_conf(served)
    port = served.start()
    try:
        with tempfile.TemporaryDirectory(prefix="interject-build-") as folder:
            secrets = {
                "pip.conf": conf.replace("{port}", str(port)),
                "npmrc": npmrc(),
            }
            options = []
            for name, text in secrets.items():
                path = Path(folder) / name
                path.write_text(text, encoding="utf-8")
                options += ["--secret", f"id={name},src={path}"]
            options += ["--secret", f"id=ca-certificates.crt,src={ca_bundle()}"]
            yield options, torch_index
    finally:
        served.stop()


def build(tag: str = IMAGE, no_cache: bool = False, log: Path | None = None) -> dict:
    """Build the Dockerfile on the local bases; its figures (also in var/image/build.json)."""
    for base in (NODE_BASE, PYTHON_BASE):
        if not image_exists(base):
            raise RuntimeError(f"no {base}: run deploy/image/build_bases.sh (make image-test does)")
    log = log or FIGURES / "build.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with build_secrets() as (secret_options, torch_index):
        command = ["build", "--network", "host", "--progress", "plain", "-t", tag]
        command += ["--build-arg", f"NODE_IMAGE={NODE_BASE}", "--build-arg", f"PYTHON_IMAGE={PYTHON_BASE}"]
        command += ["--build-arg", f"TORCH_INDEX_URL={torch_index}", *secret_options]
        if no_cache:
            command.append("--no-cache")
        started = time.monotonic()
        env = {**os.environ, "DOCKER_BUILDKIT": "1"}
        result = docker(*command, str(PROJECT_ROOT), timeout=3600, check=False, env=env)
        seconds = time.monotonic() - started
    log.write_text(result.stdout + result.stderr, encoding="utf-8")
    if result.returncode != 0:
        raise RuntimeError(f"docker build failed ({result.returncode}); the log is {log}:\n{result.stderr[-4000:]}")
    # The image this tag had before (untagged now) and its build cache hold a whole dependency layer each:
    # gigabytes within a few builds. The cache of the newest build stays (the next build reuses it).
    docker("image", "prune", "--force", timeout=300)
    docker("builder", "prune", "--force", "--keep-storage", "2GB", timeout=300)
    cached = len(re.findall(r"^#\d+ CACHED$", result.stderr, re.MULTILINE))
    figures = {
        "image": tag,
        "build_s": round(seconds, 1),
        "no_cache": no_cache,
        "steps_cached": cached,
        "context_mb": round(context_size() / 1e6, 2),
        **image_figures(tag),
    }
    FIGURES.mkdir(parents=True, exist_ok=True)
    (FIGURES / "build.json").write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
    return figures


def image_figures(tag: str) -> dict:
    inspected = json.loads(docker("image", "inspect", tag).stdout)[0]
    history = docker("history", "--no-trunc", "--format", "{{.Size}}\t{{.CreatedBy}}", tag).stdout
    layers = []
    for line in history.splitlines():
        size, _, created_by = line.partition("\t")
        if _size_mb(size) >= 1:
            layers.append({"mb": round(_size_mb(size), 1), "step": re.sub(r"\s+", " ", created_by)[:100]})
    return {"image_mb": round(inspected["Size"] / 1e6, 1), "large_layers": layers}


def context_size() -> int:
    """Bytes of the build context after .dockerignore, as the builder would send it (docker's own matcher)."""
    # A scratch build that copies the whole context; its size is what passed the .dockerignore.
    with tempfile.TemporaryDirectory(prefix="interject-context-") as folder:
        dockerfile = Path(folder) / "Dockerfile"
        dockerfile.write_text("FROM scratch\nCOPY . /context/\n", encoding="utf-8")
        tag = f"interject-context-probe:{os.getpid()}"
        docker("build", "-q", "-f", str(dockerfile), "-t", tag, str(PROJECT_ROOT), timeout=600)
        try:
            return json.loads(docker("image", "inspect", tag).stdout)[0]["Size"]
        finally:
            docker("image", "rm", tag, check=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    build_parser = sub.add_parser("build", help="build the image on the local bases, print its figures")
    build_parser.add_argument("--tag", default=IMAGE)
    build_parser.add_argument("--no-cache", action="store_true", help="rebuild every step (a cold build)")
    args = parser.parse_args()
    if not engine_answers():
        sys.exit("no Docker engine answers (DOCKER_HOST); deploy/image/engine.sh start, or make image-test")
    if shutil.which("npm") is None:
        sys.exit("npm is needed for the build's registry configuration")
    figures = build(args.tag, no_cache=args.no_cache)
    print("image build:", json.dumps(figures))


if __name__ == "__main__":
    main()
