"""The road benchmark on one short episode: every case it reports, with its unit."""

from __future__ import annotations

import pytest

from backend.bench import road
from tests.bench.shape import written_document

pytestmark = pytest.mark.slow


def test_every_case_on_one_step(tmp_path):
    document = written_document(road.run(seeds=(0,), steps_per_seed=1), tmp_path)
    assert document["name"] == "road"
    units = {row["case"]: row["unit"] for row in document["results"]}
    assert units == {
        "policy step: vector road vs scalar fast road": "ms CPU per policy step",
        "policy step: vector road vs stock": "ms CPU per policy step",
        "road work (15 x act + step): vector vs scalar fast road": "ms CPU per policy step",
        "road work (15 x act + step): vector vs stock": "ms CPU per policy step",
        "policy step + 15 frames rendered": "ms CPU per policy step",
        "policy step + 15 frames rendered + PNG-encoded": "ms CPU per policy step",
        "query: 2 rendered 1 s previews + the step": "ms CPU per policy step",
        "frame drawn: fast vs stock lane markings": "ms per frame",
        "frame size: PNG (ours) vs JPEG q80": "kB per frame",
        "frame encode: PNG (ours) vs JPEG q80": "ms per frame",
    }
    size = next(row for row in document["results"] if row["unit"] == "kB per frame")
    assert size["ours"] > 0 and size["baseline"] > 0  # both codecs wrote something
