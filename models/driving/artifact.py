"""The shipped driving Q-library: weights as a numpy archive, and a manifest that says what they are.

``models/pretrained/driving/`` holds ``q_network.npz`` (the dense layers of the task-conditioned Q-network,
float32) and ``manifest.json``: package versions, training steps, seed, environment configuration and
observation layout, hyperparameters, the sha256 of the weights and (once ``interject evaluate driving`` has
run) the evaluation figures. Loading checks the sha256, so a truncated or swapped file is refused, and needs
numpy only: the server and the sweeps never import torch to decide.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from backend.envs.highway import PAPER_CONFIG
from backend.envs.tasks import ENCODING_SIZE, TaskPrior, task_prior
from models.artifacts import MANIFEST_FILE, ArtifactError, package_versions, sha256_of, verified_weights, write_npz
from models.artifacts import read_manifest as read_artifact_manifest
from models.mlp import DenseLayer, TaskConditionedMLP

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "driving"
WEIGHTS_FILE = "q_network.npz"
HINT = "driving Q-library (run `interject train driving`)"

#: the observation of InterjectHighwayEnv(conditioned=True): Kinematics 5 x 5, then the task, then the command
KINEMATICS_SIZE = PAPER_CONFIG["observation"]["vehicles_count"] * len(PAPER_CONFIG["observation"]["features"])
TASK_START = KINEMATICS_SIZE
PACKAGES = ("numpy", "torch", "stable-baselines3", "gymnasium", "highway-env", "interject")


def export_network(network: TaskConditionedMLP, out_dir: Path, training: dict, prior: TaskPrior) -> Path:
    """Write the weights and a fresh manifest (evaluation figures of an older manifest are dropped, since
    they described other weights); ``prior`` is the task prior the network was trained on. Returns the
    manifest path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    weights_path = out_dir / WEIGHTS_FILE
    arrays = {}
    for k, layer in enumerate(network.layers):
        arrays[f"weight_{k}"] = layer.weight
        arrays[f"bias_{k}"] = layer.bias
    write_npz(weights_path, arrays)
    manifest = {
        "name": "interject driving task-conditioned DQN",
        "weights": WEIGHTS_FILE,
        "sha256": sha256_of(weights_path),
        "layers": [list(layer.weight.shape) for layer in network.layers],
        "observation": {
            "env": "backend.envs.highway.InterjectHighwayEnv(conditioned=True)",
            "kinematics": [0, TASK_START],
            "task_encoding": [TASK_START, TASK_START + network.task_dim],
            "previous_command": [TASK_START + network.task_dim, network.input_dim],
        },
        "env_config": {**PAPER_CONFIG, "task_prior": prior.name},
        "packages": package_versions(PACKAGES),
        "training": training,
        "evaluation": None,
    }
    manifest_path = out_dir / MANIFEST_FILE
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest_path


def read_manifest(directory: Path = PRETRAINED_DIR) -> dict:
    """The manifest of an artifact folder."""
    return read_artifact_manifest(directory, HINT)


def load_network(directory: Path = PRETRAINED_DIR) -> TaskConditionedMLP:
    """The shipped network, after checking its sha256 against the manifest."""
    manifest = read_manifest(directory)
    weights_path = verified_weights(directory, manifest)
    with np.load(weights_path) as archive:
        count = len(manifest["layers"])
        layers = [DenseLayer(archive[f"weight_{k}"], archive[f"bias_{k}"]) for k in range(count)]
    start, stop = manifest["observation"]["task_encoding"]
    if stop - start != ENCODING_SIZE:
        raise ArtifactError(f"the artifact's task encoding has {stop - start} entries, this code uses {ENCODING_SIZE}")
    return TaskConditionedMLP(layers, start, stop - start)


def load_task_prior(directory: Path = PRETRAINED_DIR) -> TaskPrior:
    """The task prior an artifact's network was trained on: hypotheses for it must be drawn from (and encoded
    with) this prior."""
    return task_prior(read_manifest(directory)["env_config"]["task_prior"])


def network_from_checkpoint(model_zip: Path) -> TaskConditionedMLP:
    """The Q-network of a stable-baselines3 DQN checkpoint, laid out as the conditioned observation."""
    from stable_baselines3 import DQN

    model = DQN.load(model_zip, device="cpu")
    return TaskConditionedMLP.from_sb3(model, TASK_START, ENCODING_SIZE)
