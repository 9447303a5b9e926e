"""deploy/provision.sh: quiet on a provisioned machine, and on one that lacks something it names what is missing
and, without root, the exact command to run (the CI machine itself is provisioned, so the lack is simulated by
a PATH without that program)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from backend.server.settings import PROJECT_ROOT

SCRIPT = PROJECT_ROOT / "deploy" / "provision.sh"
PROGRAMS = ("bash", "python3.11", "chromium", "nginx", "node", "npm", "pg_isready", "pg_ctlcluster", "id", "ls", "sort")


def path_without(tmp_path: Path, missing: str) -> str:
    """A PATH folder holding links to every program the script looks for, except ``missing``."""
    folder = tmp_path / "bin"
    folder.mkdir()
    for name in PROGRAMS:
        # the interpreter itself, not a version manager's shim (which needs its own PATH)
        found = str(Path(sys.base_prefix) / "bin" / name) if name == "python3.11" else shutil.which(name)
        if name != missing and found is not None:
            (folder / name).symlink_to(found)
    return str(folder)


def run(path: str, *args: str, user: int | None = None) -> subprocess.CompletedProcess[str]:
    command = [str(SCRIPT), *args]
    if user is not None:
        command = [str(shutil.which("setpriv")), f"--reuid={user}", f"--regid={user}", "--clear-groups", *command]
    return subprocess.run(command, env={**os.environ, "PATH": path}, capture_output=True, text=True, timeout=60)


def test_a_provisioned_machine_passes_quietly():
    result = run(os.environ["PATH"])
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""


def test_check_names_what_is_missing(tmp_path):
    result = run(path_without(tmp_path, "chromium"), "--check")
    assert result.returncode == 1
    assert "missing: chromium" in result.stderr


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None, reason="needs root to drop to a user")
def test_without_root_it_prints_the_command_to_run():
    with tempfile.TemporaryDirectory() as folder:  # not under pytest's tmp_path, which only root may enter
        os.chmod(folder, 0o755)
        result = run(path_without(Path(folder), "nginx"), user=65534)  # nobody
    assert result.returncode == 1, result.stderr
    missing_line = result.stderr.splitlines()[0]
    assert missing_line.startswith("provision: missing: ") and "nginx" in missing_line.split()  # (root's own
    # interpreter may be out of nobody's reach too, and is then named as well)
    assert f"run: sudo {SCRIPT}" in result.stderr
