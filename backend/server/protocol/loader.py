"""Reading a protocol from YAML, with every problem reported at its line and column in the file.

Problems come in three layers, each reported in full: YAML syntax (and duplicate keys, which PyYAML
would silently collapse), the schema (types, ranges, unknown keys), then cross-field consistency.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from backend.server.protocol.schema import Protocol, SemanticProblemsError

Location = tuple[str | int, ...]
_DISCRIMINATORS = ("method", "kind")


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a protocol file."""

    location: str
    message: str
    line: int | None = None
    column: int | None = None

    def format(self, source: str) -> str:
        """``source:line:column: location: message``, the form editors and CI logs link."""
        where = source if self.line is None else f"{source}:{self.line}:{self.column}"
        return f"{where}: {self.location or '(top level)'}: {self.message}"


class ProtocolError(Exception):
    """A protocol file that cannot be used, with every problem found."""

    def __init__(self, source: str, problems: list[Problem]):
        self.source = source
        self.problems = problems
        super().__init__("\n".join(problem.format(source) for problem in problems))


@dataclass(frozen=True)
class LoadedProtocol:
    """A validated protocol with the exact text it came from and that text's sha256 (stamped on all data)."""

    protocol: Protocol
    text: str
    sha256: str


def protocol_sha256(text: str) -> str:
    """Hex sha256 of the protocol text as stored (UTF-8)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _marks(node: yaml.Node, path: Location, out: dict[Location, tuple[int, int]], problems: list[Problem]) -> None:
    """Record the 1-based (line, column) of every value under ``node``, keyed by its path; flag duplicate keys."""
    out.setdefault(path, (node.start_mark.line + 1, node.start_mark.column + 1))
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = key_node.value
            child = (*path, key)
            if key in seen:
                problems.append(
                    Problem(
                        format_location(child),
                        f"duplicate key {key!r}",
                        key_node.start_mark.line + 1,
                        key_node.start_mark.column + 1,
                    )
                )
                continue
            seen.add(key)
            out[child] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            _marks(value_node, child, out, problems)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            _marks(item, (*path, index), out, problems)


def format_location(location: Location) -> str:
    """``conditions[1].c`` for ``("conditions", 1, "c")``."""
    text = ""
    for part in location:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _value_at(data: Any, path: Location) -> Any:
    for part in path:
        in_mapping = isinstance(data, dict) and part in data
        in_sequence = isinstance(data, list) and isinstance(part, int) and 0 <= part < len(data)
        if not (in_mapping or in_sequence):
            return None
        data = data[part]
    return data


def _locate(
    location: Location, data: Any, marks: dict[Location, tuple[int, int]]
) -> tuple[Location, tuple[int, int] | None]:
    """The path as written in the file (discriminator tags dropped) and the mark of its deepest existing part."""
    path: Location = ()
    shown: list[str | int] = []
    mark = marks.get(())
    for part in location:
        candidate = (*path, part)
        if candidate in marks:
            path = candidate
            mark = marks[candidate]
            shown.append(part)
            continue
        node = _value_at(data, path)
        if isinstance(node, dict) and any(node.get(key) == part for key in _DISCRIMINATORS):
            continue  # pydantic names the union member it tried; the file has no such level
        shown.append(part)
    return tuple(shown), mark


def _problems_from(error: ValidationError, data: Any, marks: dict[Location, tuple[int, int]]) -> list[Problem]:
    problems = []
    for item in error.errors():
        location: Location = tuple(item["loc"])
        ctx_error = (item.get("ctx") or {}).get("error")
        entries: list[tuple[Location, str]]
        if isinstance(ctx_error, SemanticProblemsError):
            entries = [((*location, *sub), message) for sub, message in ctx_error.problems]
        else:
            message = item["msg"].removeprefix("Value error, ")
            if item["type"] == "extra_forbidden":
                message = "unknown key (not part of the protocol schema)"
            entries = [(location, message)]
        for where, message in entries:
            shown, mark = _locate(where, data, marks)
            line, column = mark if mark is not None else (None, None)
            problems.append(Problem(format_location(shown), message, line, column))
    return problems


def parse_protocol(text: str, source: str = "<protocol>") -> LoadedProtocol:
    """Validate protocol YAML; raise :class:`ProtocolError` listing every problem with its place in the text."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, column = (mark.line + 1, mark.column + 1) if mark is not None else (None, None)
        raise ProtocolError(source, [Problem("", f"YAML syntax: {exc.problem or exc}", line, column)]) from exc
    except yaml.YAMLError as exc:
        raise ProtocolError(source, [Problem("", f"YAML: {exc}")]) from exc
    if root is None or not isinstance(data, dict):
        raise ProtocolError(source, [Problem("", "a protocol is a YAML mapping (key: value lines)", 1, 1)])
    marks: dict[Location, tuple[int, int]] = {}
    problems: list[Problem] = []
    _marks(root, (), marks, problems)
    try:
        protocol = Protocol.model_validate(data)
    except ValidationError as exc:
        problems.extend(_problems_from(exc, data, marks))
        protocol = None
    if problems or protocol is None:
        problems.sort(key=lambda problem: (problem.line or 0, problem.column or 0))
        raise ProtocolError(source, problems)
    return LoadedProtocol(protocol=protocol, text=text, sha256=protocol_sha256(text))


def load_protocol(path: Path) -> LoadedProtocol:
    """Read and validate a protocol file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(str(path), [Problem("", f"cannot read the file: {exc}")]) from exc
    return parse_protocol(text, source=str(path))


def protocol_json_schema() -> dict[str, Any]:
    """The JSON Schema of protocols, as committed in ``study_protocols/protocol.schema.json``."""
    schema = Protocol.model_json_schema(mode="validation")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


def protocol_json_schema_text() -> str:
    """The committed schema file's exact text."""
    return json.dumps(protocol_json_schema(), indent=2, ensure_ascii=False) + "\n"
