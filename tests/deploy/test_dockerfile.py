"""The Dockerfile's commands are the README's: its RUN and CMD lines, with the migration step compose runs,
are exactly the "without Docker" block of the README's deployment section, in order.
"""

from __future__ import annotations

import json
import re

import yaml

from backend.server.settings import PROJECT_ROOT

DOCKERFILE = PROJECT_ROOT / "Dockerfile"
README = PROJECT_ROOT / "README.md"


def dockerfile_instructions() -> list[tuple[str, str]]:
    """(instruction, argument) pairs, continuation lines joined and comments dropped."""
    joined = re.sub(r"\\\n\s*", " ", DOCKERFILE.read_text(encoding="utf-8"))
    pairs = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            instruction, _, argument = line.partition(" ")
            pairs.append((instruction.upper(), argument.strip()))
    return pairs


def readme_block(heading: str) -> list[str]:
    """Commands of the first ``sh`` block after ``heading`` (comments and blank lines dropped)."""
    text = README.read_text(encoding="utf-8")
    start = text.index(heading)
    block = re.search(r"```sh\n(.*?)```", text[start:], re.DOTALL)
    assert block is not None, f"no sh block after {heading!r}"
    commands = [line.split(" #")[0].strip() for line in block.group(1).splitlines()]
    return [command for command in commands if command and not command.startswith("#")]


def test_the_readme_documents_the_dockerfiles_commands():
    instructions = dockerfile_instructions()
    runs = [argument for instruction, argument in instructions if instruction == "RUN"]
    (cmd,) = [json.loads(argument) for instruction, argument in instructions if instruction == "CMD"]
    compose = yaml.safe_load((PROJECT_ROOT / "docker-compose.yml").read_text(encoding="utf-8"))
    migrate = " ".join(compose["services"]["migrate"]["command"])
    assert readme_block("Without Docker") == [*runs, migrate, " ".join(cmd)]


def test_the_image_is_built_in_two_stages_with_the_pinned_cpu_torch():
    instructions = dockerfile_instructions()
    stages = [argument for instruction, argument in instructions if instruction == "FROM"]
    assert stages[0].startswith("node:20.19") and stages[0].endswith(" AS frontend")
    assert stages[1].startswith("python:3.11-slim") and stages[1].endswith(" AS runtime")
    pyproject = (PROJECT_ROOT / "pyproject.toml").read_text(encoding="utf-8")
    (torch_pin,) = re.findall(r'"(torch==[^"]+)"', pyproject)
    assert f"RUN pip install --index-url https://download.pytorch.org/whl/cpu {torch_pin}" in {
        f"{i} {a}" for i, a in instructions
    }
    copies = [argument for instruction, argument in instructions if instruction == "COPY"]
    assert "models/ models/" in copies  # the shipped driving model travels with the code
    assert "--from=frontend /app/frontend/dist frontend/dist" in copies
    assert (PROJECT_ROOT / "models" / "pretrained" / "driving" / "manifest.json").is_file()
    ignored = (PROJECT_ROOT / ".dockerignore").read_text(encoding="utf-8").splitlines()
    assert "models/pretrained" not in ignored and {".venv", "var", "frontend/node_modules"} <= set(ignored)
    assert ("USER", "interject") in instructions
