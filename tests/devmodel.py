"""A DEVELOPMENT driving network, for tests only: a small task-conditioned MLP with seeded random weights.

It is not a trained model and is never shipped. It has the shipped artifact's input layout (Kinematics 25,
task encoding 11, last command 3), so everything that loads a network through the real artifact path (the
study server's episodes, the sweeps, the evaluation, the calibration) runs on it, and Q-values whose spread
across tasks makes the strategies ask. Its manifest says ``"development": true``.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from backend.envs.tasks import DEFAULT_PRIOR, ENCODING_SIZE
from models.driving.artifact import TASK_START, Role, export_network
from models.mlp import DenseLayer, TaskConditionedMLP

INPUT_SIZE = TASK_START + ENCODING_SIZE + 3


def development_network(seed: int = 0, hidden: int = 32) -> TaskConditionedMLP:
    """Random weights (seeded), two hidden layers, scaled so Q-values differ by tenths between actions and tasks."""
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


def export_development_network(out_dir: Path, seed: int = 0, hidden: int = 32, role: Role = "robot") -> Path:
    """Write the development network as an artifact folder (what INTERJECT_MODEL_DIR points at in tests);
    ``role="people"`` makes it a development people model."""
    training = {"development": True, "seed": seed, "hidden": hidden, "note": "random weights, tests only"}
    export_network(development_network(seed, hidden), out_dir, training, DEFAULT_PRIOR, role)
    return out_dir
