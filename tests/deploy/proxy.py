"""nginx from the Debian package as a local reverse proxy over loopback instances, with deploy/'s own template.

The test renders ``deploy/nginx/interject.conf.template`` (the file docker-compose.yml mounts) with loopback
upstreams, wraps it in a minimal main configuration whose pid, logs and temp folders live in a tmp dir,
and runs ``nginx -g 'daemon off;'`` as a child process it stops afterwards.
"""

from __future__ import annotations

import getpass
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from string import Template

from backend.server.readiness import NotReadyError, wait_until_healthy
from backend.server.settings import PROJECT_ROOT

TEMPLATE = PROJECT_ROOT / "deploy" / "nginx" / "interject.conf.template"


def render_site(upstreams: list[str], listen: str) -> str:
    """The template with its two placeholders filled; nginx's own ``$variables`` stay as they are."""
    servers = " ".join(f"server {address} max_fails=1 fail_timeout=5s;" for address in upstreams)
    return Template(TEMPLATE.read_text(encoding="utf-8")).safe_substitute(
        INTERJECT_UPSTREAM_SERVERS=servers, INTERJECT_LISTEN=listen
    )


def main_config(folder: Path, site: Path) -> str:
    """A main configuration that writes nothing outside ``folder``."""
    user = f"user {getpass.getuser()};\n" if getpass.getuser() == "root" else ""
    temp = "\n".join(
        f"    {name}_temp_path {folder / name};" for name in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    return (
        f"{user}worker_processes 1;\npid {folder / 'nginx.pid'};\nerror_log {folder / 'error.log'} warn;\n"
        f"events {{ worker_connections 512; }}\n"
        "http {\n    log_format upstream '$request_uri $upstream_addr $status';\n"
        f"    access_log {folder / 'access.log'} upstream;\n{temp}\n    include {site};\n}}\n"
    )


@dataclass
class NginxProxy:
    folder: Path
    port: int
    upstreams: list[str]
    process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 20) -> None:
        binary = shutil.which("nginx") or "/usr/sbin/nginx"
        if not Path(binary).exists():
            raise RuntimeError("nginx is not installed: apt-get install -y nginx")
        self.folder.mkdir(parents=True, exist_ok=True)
        site = self.folder / "interject.conf"
        site.write_text(render_site(self.upstreams, f"127.0.0.1:{self.port}"), encoding="utf-8")
        config = self.folder / "nginx.conf"
        config.write_text(main_config(self.folder, site), encoding="utf-8")
        check = subprocess.run([binary, "-t", "-p", str(self.folder), "-c", str(config)], capture_output=True)
        if check.returncode != 0:
            raise RuntimeError(f"nginx refuses the configuration:\n{check.stderr.decode()}")
        with (self.folder / "stderr.log").open("wb") as stderr:
            self.process = subprocess.Popen(
                [binary, "-p", str(self.folder), "-c", str(config), "-g", "daemon off;"],
                stdout=subprocess.DEVNULL,
                stderr=stderr,
            )
        try:
            wait_until_healthy(self.url, self.process, timeout_s, poll_s=0.1)
        except NotReadyError as exc:
            raise RuntimeError(f"nginx: {exc}") from exc

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
