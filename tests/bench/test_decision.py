"""The whole-decision benchmark at tiny library sizes, and its baseline's Q-values against ours."""

from __future__ import annotations

import numpy as np

from backend.bench import decision
from backend.envs.tasks import sample_tasks
from models.mlp import BoundLibrary
from tests.bench.shape import written_document


def test_one_case_per_size(tmp_path):
    document = written_document(decision.run(sizes=(2, 3)), tmp_path)
    assert document["name"] == "decision"
    assert [row["case"] for row in document["results"]] == ["N=2, A=5", "N=3, A=5"]
    assert {row["unit"] for row in document["results"]} == {"ms per decision"}


def test_the_baseline_computes_the_same_q_values(rng):
    network, _ = decision.bench_network(rng)
    tasks = np.stack([t.encode() for t in sample_tasks(rng, 4)])
    obs = rng.uniform(-1, 1, size=network.input_dim).astype(np.float32)
    baseline = decision.per_hypothesis_q(network, obs, tasks, decision.torch_modules(network))
    np.testing.assert_allclose(baseline, BoundLibrary(network, tasks).q_values(obs), rtol=1e-4, atol=1e-5)
