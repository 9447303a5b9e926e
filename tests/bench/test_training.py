"""The training-throughput benchmark on a few steps: its cases, units and direction."""

from __future__ import annotations

import pytest

from backend.bench import training
from tests.bench.shape import written_document

pytestmark = pytest.mark.slow


def test_every_case_on_a_few_steps(tmp_path):
    result = training.run(steps=3, chunk=2)
    document = written_document(result, tmp_path)
    assert document["name"] == "training"
    assert {row["case"]: row["unit"] for row in document["results"]} == {
        "DQN training: vector road vs scalar fast road": "env steps per CPU second",
        "DQN training: vector road vs stock": "env steps per CPU second",
    }
    for case in result.cases:  # a throughput: the ratio is ours / baseline
        assert case.higher_is_better and case.ours > 0 and case.ratio == case.ours / case.baseline
