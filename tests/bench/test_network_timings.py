"""The figures the network bench reads from the browser's timing marks (backend/bench/netem/timings.py)."""

from __future__ import annotations

import math

import pytest

from backend.bench.netem.timings import answer_to_ack, frame_gaps, percentile, query_to_previews


def _frame(t: float, run: int) -> dict:
    return {"kind": "frame", "t": t, "run": run, "step": 0, "index": 0, "playout": "buffer"}


def test_frame_gaps_stay_within_a_run():
    marks = [
        _frame(0, 1),
        _frame(66, 1),
        _frame(140, 1),
        {"kind": "query", "t": 150, "run": 0, "queryId": "q1-0"},
        _frame(5000, 2),  # after the answer: the pause is no gap
        _frame(5070, 2),
        _frame(9000, 3),  # after a reconnection
    ]
    assert frame_gaps(marks) == [66, 74, 70]
    assert frame_gaps([]) == []


def test_previews_count_from_the_latest_asking_and_acks_from_the_first_answer():
    marks = [
        {"kind": "query", "t": 100, "run": 0, "queryId": "q1-0"},
        {"kind": "query", "t": 900, "run": 0, "queryId": "q1-0"},  # asked again after a reconnection
        {"kind": "previews", "t": 1200, "run": 0, "queryId": "q1-0"},
        {"kind": "answer", "t": 2000, "run": 0, "queryId": "q1-0"},
        {"kind": "answer", "t": 2500, "run": 0, "queryId": "q1-0"},
        {"kind": "ack", "t": 2600, "run": 0, "queryId": "q1-0"},
        {"kind": "ack", "t": 2700, "run": 0, "queryId": "q1-0"},  # a duplicate ack is not a second answer
        {"kind": "query", "t": 3000, "run": 0, "queryId": "q2-0"},
        {"kind": "previews", "t": 3400, "run": 0, "queryId": "q2-0"},
        {"kind": "ack", "t": 3500, "run": 0, "queryId": "q3-0"},  # never answered here: no pair
    ]
    assert query_to_previews(marks) == [300, 400]
    assert answer_to_ack(marks) == [600]


def test_percentiles():
    assert percentile([10, 20, 30, 40, 50], 50) == 30
    assert percentile(list(range(101)), 95) == pytest.approx(95)
    assert math.isnan(percentile([], 95))
