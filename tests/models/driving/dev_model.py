"""A DEVELOPMENT driving network for tests only: seeded random weights in the shipped layout.

Tests of the sweeps, the evaluation and the calibration need a network that loads through the real
artifact path; they must never use it as a trained model.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from backend.envs.tasks import ENCODING_SIZE
from models.driving.artifact import TASK_START, export_network
from models.mlp import DenseLayer, TaskConditionedMLP


def write_dev_model(out: Path, seed: int = 0, hidden: int = 16) -> Path:
    """Export a seeded random network of one hidden layer to ``out``; returns ``out``."""
    rng = np.random.default_rng(seed)
    sizes = [TASK_START + ENCODING_SIZE + 3, hidden, 5]
    layers = [
        DenseLayer((rng.normal(size=(o, i)) / np.sqrt(i)).astype(np.float32), rng.normal(size=o).astype(np.float32))
        for i, o in itertools.pairwise(sizes)
    ]
    export_network(TaskConditionedMLP(layers, TASK_START, ENCODING_SIZE), out, training={"development": True})
    return out
