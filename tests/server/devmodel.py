"""A development Q-library for tests: a small task-conditioned MLP with seeded random weights.

Clearly not a trained model (it is never shipped): it has the shipped artifact's input layout (Kinematics 25,
task encoding 11, command 3) so the whole episode path runs, and Q-values whose spread makes strategies ask.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from backend.envs.tasks import ENCODING_SIZE
from models.driving.artifact import TASK_START, export_network
from models.mlp import DenseLayer, TaskConditionedMLP

INPUT_SIZE = TASK_START + ENCODING_SIZE + 3


def development_network(seed: int = 0, hidden: int = 32) -> TaskConditionedMLP:
    """Random weights (seeded), scaled so that Q-values differ by tenths between actions and tasks."""
    rng = np.random.default_rng(seed)
    sizes = [INPUT_SIZE, hidden, hidden, 5]
    layers = [
        DenseLayer(
            rng.normal(0, 1 / np.sqrt(n_in), (n_out, n_in)).astype(np.float32),
            rng.normal(0, 0.1, n_out).astype(np.float32),
        )
        for n_in, n_out in itertools.pairwise(sizes)
    ]
    layers[0].weight[:, TASK_START : TASK_START + ENCODING_SIZE] *= 4.0  # tasks must disagree for queries to pay
    return TaskConditionedMLP(layers, TASK_START, ENCODING_SIZE)


def export_development_network(out_dir: Path, seed: int = 0) -> Path:
    """Write the development network as an artifact folder (what INTERJECT_MODEL_DIR points at in tests)."""
    export_network(development_network(seed), out_dir, {"development": True, "seed": seed, "note": "random weights"})
    return out_dir
