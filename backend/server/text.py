"""Text from browsers, normalised to what both databases store, and the JSON-safe range of numbers.

PostgreSQL's ``text`` cannot hold NUL and neither database can hold a lone UTF-16 surrogate (not Unicode
text at all), while SQLite would store NUL silently: so the same input must not succeed on one and fail
with a 500 on the other. Every string a participant sends is NFC-normalised (one stored form for what looks
the same), loses its control characters but tab, line feed and carriage return (invisible, and a NUL ends
C strings in the tools that read exports), and is refused when it holds a surrogate.

Integers are kept within JavaScript's safe range (|n| < 2^53), so any value stored can be written as JSON,
read back by a browser, compared and formatted without overflow.
"""

from __future__ import annotations

import math
import re
import unicodedata
from typing import Annotated

from pydantic import AfterValidator, Field, StrictFloat, StrictInt

MAX_SAFE_INTEGER = 2**53 - 1
CONTROL_CHARACTERS = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
_SURROGATE = re.compile(r"[\ud800-\udfff]")


def clean_text(value: str) -> str:
    """``value`` NFC-normalised without control characters (tab, line breaks kept); ValueError on surrogates."""
    if _SURROGATE.search(value):
        raise ValueError("the text holds an unpaired UTF-16 surrogate, which is not a character")
    return CONTROL_CHARACTERS.sub("", unicodedata.normalize("NFC", value))


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("a finite number is expected")
    return value


CLEAN_TEXT = AfterValidator(clean_text)
"""Metadata for ``Annotated[str, Field(...), CLEAN_TEXT]``: the string is stored normalised (module docstring)."""

SafeInt = Annotated[StrictInt, Field(ge=-MAX_SAFE_INTEGER, le=MAX_SAFE_INTEGER)]
"""An integer JSON and every browser represent exactly."""

FiniteFloat = Annotated[StrictFloat, AfterValidator(_finite)]
"""A float that is neither infinite nor NaN (JSON has neither; PostgreSQL's json refuses NaN)."""
