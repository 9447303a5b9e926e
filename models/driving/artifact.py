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
from typing import Literal

import numpy as np

from backend.envs.highway import PAPER_CONFIG
from backend.envs.tasks import ENCODING_SIZE, TaskPrior, task_prior
from models.artifacts import MANIFEST_FILE, ArtifactError, package_versions, sha256_of, verified_weights, write_npz
from models.artifacts import read_manifest as read_artifact_manifest
from models.mlp import DenseLayer, TaskConditionedMLP

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "driving"
PEOPLE_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "driving_people"
"""The people model: an independent network that simulated people answer by (analysis.teacher), never the robot's."""
WEIGHTS_FILE = "q_network.npz"
HINT = "driving Q-library (run `interject train driving`)"
Role = Literal["robot", "people"]
ROLES: tuple[Role, ...] = ("robot", "people")
"""What a network is for: the robot's library of task hypotheses, or the model simulated people answer by. A
manifest without a role is a robot library (every artifact before the people model)."""


class WrongRoleError(ArtifactError):
    """A network was loaded for a role its manifest does not give it (the people model as the robot's library)."""


#: the observation of InterjectHighwayEnv(conditioned=True): Kinematics 5 x 5, then the task, then the command
KINEMATICS_SIZE = PAPER_CONFIG["observation"]["vehicles_count"] * len(PAPER_CONFIG["observation"]["features"])
TASK_START = KINEMATICS_SIZE
PACKAGES = ("numpy", "torch", "stable-baselines3", "gymnasium", "highway-env", "interject")


def export_network(
    network: TaskConditionedMLP, out_dir: Path, training: dict, prior: TaskPrior, role: Role = "robot"
) -> Path:
    """Write the weights and a fresh manifest (evaluation figures of an older manifest are dropped, since
    they described other weights); ``prior`` is the task prior the network was trained on and ``role`` what
    it is for. Returns the manifest path."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; one of {', '.join(ROLES)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    weights_path = out_dir / WEIGHTS_FILE
    arrays = {}
    for k, layer in enumerate(network.layers):
        arrays[f"weight_{k}"] = layer.weight
        arrays[f"bias_{k}"] = layer.bias
    write_npz(weights_path, arrays)
    manifest = {
        "name": "interject driving task-conditioned DQN" + (" (people model)" if role == "people" else ""),
        "role": role,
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


def read_manifest(directory: Path = PRETRAINED_DIR, role: Role = "robot") -> dict:
    """The manifest of an artifact folder, refused unless the network is for ``role``: the server, the sweeps
    and every robot library read with the default, so the people model can never become the robot's."""
    manifest = read_artifact_manifest(directory, HINT)
    found = manifest.get("role", "robot")
    if found != role:
        raise WrongRoleError(f"{directory} holds a {found} network, not a {role} network")
    return manifest


def load_network(directory: Path = PRETRAINED_DIR, role: Role = "robot") -> TaskConditionedMLP:
    """The network for ``role`` (:func:`read_manifest`), after checking its sha256 against the manifest."""
    manifest = read_manifest(directory, role)
    weights_path = verified_weights(directory, manifest)
    with np.load(weights_path) as archive:
        count = len(manifest["layers"])
        layers = [DenseLayer(archive[f"weight_{k}"], archive[f"bias_{k}"]) for k in range(count)]
    start, stop = manifest["observation"]["task_encoding"]
    if stop - start != ENCODING_SIZE:
        raise ArtifactError(f"the artifact's task encoding has {stop - start} entries, this code uses {ENCODING_SIZE}")
    return TaskConditionedMLP(layers, start, stop - start)


def load_task_prior(directory: Path = PRETRAINED_DIR, role: Role = "robot") -> TaskPrior:
    """The task prior an artifact's network was trained on: hypotheses for it must be drawn from (and encoded
    with) this prior."""
    return task_prior(read_manifest(directory, role)["env_config"]["task_prior"])


def network_from_checkpoint(model_zip: Path) -> TaskConditionedMLP:
    """The Q-network of a stable-baselines3 DQN checkpoint, laid out as the conditioned observation."""
    from stable_baselines3 import DQN

    model = DQN.load(model_zip, device="cpu")
    return TaskConditionedMLP.from_sb3(model, TASK_START, ENCODING_SIZE)
