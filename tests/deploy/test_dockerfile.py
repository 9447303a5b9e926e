"""The Dockerfile's commands are the README's: its RUN and CMD lines, with the migration step compose runs,
are exactly the "without Docker" block of the README's deployment section, in order.

RUN lines are read as a shell would run them: their BuildKit ``--mount`` options (the optional secrets
that carry a machine's package-index configuration) dropped, build arguments at their defaults.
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


def build_arguments(instructions: list[tuple[str, str]]) -> dict[str, str]:
    """Each ARG's default (an ARG without one is absent)."""
    pairs = [argument.partition("=") for instruction, argument in instructions if instruction == "ARG"]
    return {name: default for name, equals, default in pairs if equals}


def expand(argument: str, arguments: dict[str, str]) -> str:
    return re.sub(r"\$\{(\w+)\}|\$(\w+)", lambda m: arguments.get(m[1] or m[2], m[0]), argument)


def run_commands(instructions: list[tuple[str, str]]) -> list[str]:
    """The RUN lines' commands: mount options dropped, build arguments at their defaults."""
    arguments = build_arguments(instructions)
    runs = [argument for instruction, argument in instructions if instruction == "RUN"]
    return [expand(re.sub(r"^(--mount=\S+\s+)+", "", run), arguments) for run in runs]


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
    runs = run_commands(instructions)
    (cmd,) = [json.loads(argument) for instruction, argument in instructions if instruction == "CMD"]
    compose = yaml.safe_load((PROJECT_ROOT / "docker-compose.yml").read_text(encoding="utf-8"))
    migrate = " ".join(compose["services"]["migrate"]["command"])
    assert readme_block("Without Docker") == [*runs, migrate, " ".join(cmd)]


def test_the_image_is_built_in_two_stages_with_the_pinned_cpu_torch():
    instructions = dockerfile_instructions()
    arguments = build_arguments(instructions)
    stages = [expand(argument, arguments) for instruction, argument in instructions if instruction == "FROM"]
    assert stages[0].startswith("node:20.19") and stages[0].endswith(" AS frontend")
    assert stages[1].startswith("python:3.11-slim") and stages[1].endswith(" AS runtime")
    pyproject = (PROJECT_ROOT / "pyproject.toml").read_text(encoding="utf-8")
    (torch_pin,) = re.findall(r'"(torch==[^"]+)"', pyproject)
    assert f"pip install --index-url https://download.pytorch.org/whl/cpu {torch_pin}" in run_commands(instructions)
    copies = [argument for instruction, argument in instructions if instruction == "COPY"]
    assert "models/ models/" in copies  # the shipped driving model travels with the code
    assert "--from=frontend /app/frontend/dist frontend/dist" in copies
    assert (PROJECT_ROOT / "models" / "pretrained" / "driving" / "manifest.json").is_file()
    ignored = (PROJECT_ROOT / ".dockerignore").read_text(encoding="utf-8").splitlines()
    assert "models/pretrained" not in ignored and {".venv", "var", "frontend/node_modules"} <= set(ignored)
    assert ("USER", "interject") in instructions


def test_the_base_images_are_build_arguments_and_mounts_are_only_optional_secrets():
    instructions = dockerfile_instructions()
    arguments = build_arguments(instructions)
    stages = [argument.split()[0] for instruction, argument in instructions if instruction == "FROM"]
    assert stages == ["${NODE_IMAGE}", "${PYTHON_IMAGE}"]
    assert arguments["NODE_IMAGE"].startswith("node:") and arguments["PYTHON_IMAGE"].startswith("python:")
    assert [instruction for instruction, _ in instructions[:2]] == ["ARG", "ARG"]  # before FROM, for FROM
    runs = [argument for instruction, argument in instructions if instruction == "RUN"]
    pairs = zip(runs, run_commands(instructions), strict=True)
    with_mounts = [(re.findall(r"--mount=(\S+)", run), command) for run, command in pairs if "--mount=" in run]
    # the package installs take the build's package-index configuration, and nothing else does
    installs = [command.split()[:2] for _, command in with_mounts]
    assert installs == [["npm", "ci"], ["pip", "install"], ["pip", "install"]]
    for mounts, _ in with_mounts:
        for mount in mounts:
            options = dict(option.partition("=")[::2] for option in mount.split(","))
            assert options["type"] == "secret" and options.get("required", "false") == "false", mount
