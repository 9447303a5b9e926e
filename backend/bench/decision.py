"""A whole driving decision: Q[N, A] for N = 313 hypotheses plus EVOI over all pairs.

Ours: one batched numpy pass of the task-conditioned network with the task half of the first layer
precomputed (models.mlp.BoundLibrary). Baseline: the prototype's path, one forward pass per hypothesis
(torch, batch of one), then the same EVOI. Both use the shipped network when it exists, else a seeded
network of the same shape (the timing does not depend on the weights).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from backend.bench.evoi import median_seconds
from backend.bench.report import BenchCase, BenchResult
from backend.compute import use_one_thread
from backend.envs.tasks import ENCODING_SIZE, sample_tasks
from backend.querying import EVOIStrategy
from models.artifacts import ArtifactError
from models.driving.artifact import TASK_START, load_network
from models.mlp import BoundLibrary, DenseLayer, TaskConditionedMLP

if TYPE_CHECKING:
    import torch

SIZES = (100, 313, 1000)
BETA = 10.0
INPUT_DIM = TASK_START + ENCODING_SIZE + 3


def bench_network(rng: np.random.Generator) -> tuple[TaskConditionedMLP, str]:
    """The shipped network, or a seeded one of the paper's shape (256 x 256) if none is shipped."""
    try:
        return load_network(), "shipped network"
    except ArtifactError:
        sizes = [INPUT_DIM, 256, 256, 5]
        layers = [
            DenseLayer((rng.normal(size=(o, i)) / np.sqrt(i)).astype(np.float32), np.zeros(o, np.float32))
            for i, o in itertools.pairwise(sizes)
        ]
        return TaskConditionedMLP(layers, TASK_START, ENCODING_SIZE), "seeded network of the shipped shape"


def per_hypothesis_q(network: TaskConditionedMLP, obs: np.ndarray, tasks: np.ndarray, modules) -> np.ndarray:
    """The prototype's path: one network evaluation per hypothesis."""
    import torch

    rows = []
    with torch.no_grad():
        for task in tasks:
            x = torch.from_numpy(network.full_inputs(network.observation_part(obs), task[None]))
            rows.append(modules(x).numpy()[0])
    return np.asarray(rows, dtype=np.float64)


def torch_modules(network: TaskConditionedMLP) -> torch.nn.Sequential:
    """The network as the prototype ran it: torch linear layers with ReLUs between them, same weights."""
    import torch

    linear: list[torch.nn.Module] = []
    for k, layer in enumerate(network.layers):
        module = torch.nn.Linear(layer.weight.shape[1], layer.weight.shape[0])
        module.weight.data = torch.from_numpy(layer.weight.copy())
        module.bias.data = torch.from_numpy(layer.bias.copy())
        linear.append(module)
        if k < len(network.layers) - 1:
            linear.append(torch.nn.ReLU())
    return torch.nn.Sequential(*linear)


def run(sizes: Sequence[int] = SIZES) -> BenchResult:
    """Median cost of one decision for each library size (``sizes``: smaller ones for a smoke test)."""

    use_one_thread()
    rng = np.random.default_rng(0)
    network, source = bench_network(rng)
    modules = torch_modules(network)
    strategy = EVOIStrategy(c=0.05)
    obs = rng.uniform(-1, 1, size=network.input_dim).astype(np.float32)
    cases = []
    for n in sizes:
        tasks = np.stack([t.encode() for t in sample_tasks(rng, n)])
        library = BoundLibrary(network, tasks)
        weights = np.full(n, 1.0 / n)

        def ours(library=library, weights=weights):
            strategy.decide(library.q_values(obs), weights, BETA, rng)

        def baseline(tasks=tasks, weights=weights):
            strategy.decide(per_hypothesis_q(network, obs, tasks, modules), weights, BETA, rng)

        cases.append(
            BenchCase(
                f"N={n}, A=5",
                median_seconds(ours, 300) * 1e3,
                median_seconds(baseline, max(5, 3000 // n)) * 1e3,
                "ms per decision",
            )
        )
    return BenchResult("decision", f"one forward pass per hypothesis (torch, batch 1); {source}", cases)
