"""Checking survey answers against their items: every problem reported at once, nothing stored on error."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from backend.server.errors import InvalidInputError
from backend.server.protocol import ChoiceItem, LikertItem, NumberItem, SurveyItem, TextItem


@dataclass(frozen=True)
class CheckedAnswer:
    """One item's answer in its stored form."""

    item_id: str
    item_kind: str
    number: float | None = None
    text: str | None = None

    @property
    def value(self) -> float | str | None:
        return self.number if self.number is not None else self.text


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check(item: SurveyItem, value: Any) -> CheckedAnswer | str:
    """The stored answer, or why ``value`` is not an answer to ``item``.

    Numbers are compared with the item's bounds before anything converts or formats them (an integer of
    hundreds of digits must get its 422, not an OverflowError); messages name the bounds, never the value.
    """
    if isinstance(item, LikertItem):
        if not isinstance(value, int) or isinstance(value, bool):
            return f"a whole number from 1 to {item.points} is expected"
        if not 1 <= value <= item.points:
            return f"the answer is outside 1..{item.points}"
        return CheckedAnswer(item.id, item.kind, number=float(value))
    if isinstance(item, ChoiceItem):
        allowed = [option.value for option in item.options]
        if not isinstance(value, str) or value not in allowed:
            return f"one of {', '.join(allowed)} is expected"
        return CheckedAnswer(item.id, item.kind, text=value)
    if isinstance(item, NumberItem):
        if not _is_number(value):
            return "a number is expected"
        if not item.min <= value <= item.max:
            return f"the answer is outside {item.min:g}..{item.max:g}"
        if item.integer and isinstance(value, float) and not value.is_integer():
            return "a whole number is expected"
        return CheckedAnswer(item.id, item.kind, number=float(value))
    if isinstance(item, TextItem):
        if not isinstance(value, str):
            return "text is expected"
        if len(value) > item.max_length:
            return f"at most {item.max_length} characters are accepted"
        return CheckedAnswer(item.id, item.kind, text=value.strip())
    return f"unsupported item kind {item.kind!r}"


def check_answers(items: list[SurveyItem], answers: dict[str, Any]) -> list[CheckedAnswer]:
    """The stored form of a page's answers; raise :class:`InvalidInputError` listing every problem."""
    by_id = {item.id: item for item in items}
    problems = [
        {"location": f"answers.{key}", "message": "not an item of this survey", "type": "unknown_item"}
        for key in answers
        if key not in by_id
    ]
    checked = []
    for item in items:
        value = answers.get(item.id)
        if isinstance(value, str) and not value.strip() and isinstance(item, TextItem):
            value = None  # an empty text box is no answer
        if value is None:
            if item.required:
                problems.append(
                    {"location": f"answers.{item.id}", "message": "an answer is required", "type": "missing"}
                )
            continue
        result = _check(item, value)
        if isinstance(result, str):
            problems.append({"location": f"answers.{item.id}", "message": result, "type": "invalid_answer"})
        else:
            checked.append(result)
    if problems:
        summary = "; ".join(f"{p['location']}: {p['message']}" for p in problems[:5])
        raise InvalidInputError(f"invalid answers: {summary}", code="invalid_answers", problems=problems)
    return checked
