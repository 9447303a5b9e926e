"""What the browser's timing ring (frontend/src/drive/timings.ts) says about a drive: the gaps between
displayed live frames, each question's time until its previews could play, each answer's time until it was
acknowledged. Marks are the ring's entries as JSON: ``{"kind", "t", "run", "step"?, "index"?, "queryId"?}``
with ``t`` from ``performance.now()`` [ms].
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

Mark = Mapping[str, Any]


def frame_gaps(marks: Iterable[Mark]) -> list[float]:
    """Gaps [ms] between consecutive displayed live frames of the same run: the pause of a question (the
    server waits for the answer) or of a reconnection starts a new run and is no gap."""
    gaps: list[float] = []
    previous: Mark | None = None
    for mark in marks:
        if mark["kind"] != "frame":
            continue
        if previous is not None and previous["run"] == mark["run"]:
            gaps.append(float(mark["t"]) - float(previous["t"]))
        previous = mark
    return gaps


def _paired(marks: Iterable[Mark], start: str, end: str, *, first_start: bool) -> list[float]:
    """For each query id, the time from its ``start`` mark (the first one, or the latest before the end) to
    its first ``end`` mark [ms]."""
    started: dict[str, float] = {}
    done: set[str] = set()
    times: list[float] = []
    for mark in marks:
        query = mark.get("queryId")
        if query is None or query in done:
            continue
        if mark["kind"] == start and not (first_start and query in started):
            started[query] = float(mark["t"])
        elif mark["kind"] == end and query in started:
            times.append(float(mark["t"]) - started[query])
            done.add(query)
    return times


def query_to_previews(marks: Sequence[Mark]) -> list[float]:
    """Per question: from its arrival (as last asked, e.g. again after a reconnection) until both preview
    clips were complete and the options could be answered [ms]."""
    return _paired(marks, "query", "previews", first_start=False)


def answer_to_ack(marks: Sequence[Mark]) -> list[float]:
    """Per question: from the participant's answer until the server's acknowledgement arrived [ms] (an
    answer resent after a reconnection counts from the first send)."""
    return _paired(marks, "answer", "ack", first_start=True)


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (linear interpolation); NaN when there are no values."""
    return float(np.percentile(values, q)) if len(values) else float("nan")
