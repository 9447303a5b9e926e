"""The shipped pushing actor-critic: weights as a numpy archive, and a manifest that says what they are.

``models/pretrained/pushing/`` holds ``actor_critic.npz`` (actor hidden layers, mean head and both critics,
float32) and ``manifest.json``: package versions, training steps and seed, hyperparameters, the env
configuration, the observation layout, the sha256 of the weights and (once evaluated) the held-out success
rate. Loading checks the sha256 and needs numpy only, as for driving (:mod:`models.driving.artifact`).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from backend.envs.pushing import PushingConfig
from models.artifacts import MANIFEST_FILE, package_versions, sha256_of, verified_weights, write_npz
from models.artifacts import read_manifest as read_artifact_manifest
from models.mlp import DenseLayer
from models.pushing.network import GoalConditionedActorCritic, InputLayout

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "pushing"
WEIGHTS_FILE = "actor_critic.npz"
HINT = "pushing actor-critic (run `interject train pushing`)"
PACKAGES = ("numpy", "torch", "stable-baselines3", "gymnasium", "interject")


def _arrays(network: GoalConditionedActorCritic) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for k, layer in enumerate(network.actor_layers):
        arrays[f"actor_weight_{k}"], arrays[f"actor_bias_{k}"] = layer.weight, layer.bias
    arrays["mean_weight"], arrays["mean_bias"] = network.mean_layer.weight, network.mean_layer.bias
    for c, critic in enumerate(network.critic_layers):
        for k, layer in enumerate(critic):
            arrays[f"critic{c}_weight_{k}"], arrays[f"critic{c}_bias_{k}"] = layer.weight, layer.bias
    return arrays


def export_network(network: GoalConditionedActorCritic, out_dir: Path, training: dict) -> Path:
    """Write the weights and a fresh manifest (an older manifest's evaluation is dropped). Returns its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    weights_path = out_dir / WEIGHTS_FILE
    write_npz(weights_path, _arrays(network))
    manifest = {
        "name": "interject pushing goal-conditioned SAC actor-critic",
        "weights": WEIGHTS_FILE,
        "sha256": sha256_of(weights_path),
        "actor_layers": len(network.actor_layers),
        "critic_layers": [len(c) for c in network.critic_layers],
        "q": "min of the twin critics",
        "observation": {key: list(span) for key, span in network.layout.columns.items()},
        "env": "backend.envs.pushing.PlanarPushEnv",
        "env_config": asdict(PushingConfig()),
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


def write_evaluation(directory: Path, evaluation: dict) -> None:
    """Record evaluation figures in the manifest of the weights they describe."""
    manifest = read_manifest(directory)
    manifest["evaluation"] = evaluation
    (directory / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2) + "\n")


def load_network(directory: Path = PRETRAINED_DIR) -> GoalConditionedActorCritic:
    """The shipped actor-critic, after checking its sha256 against the manifest."""
    manifest = read_manifest(directory)
    weights_path = verified_weights(directory, manifest)
    with np.load(weights_path) as archive:
        actor = [
            DenseLayer(archive[f"actor_weight_{k}"], archive[f"actor_bias_{k}"])
            for k in range(manifest["actor_layers"])
        ]
        mean = DenseLayer(archive["mean_weight"], archive["mean_bias"])
        critics = [
            [DenseLayer(archive[f"critic{c}_weight_{k}"], archive[f"critic{c}_bias_{k}"]) for k in range(count)]
            for c, count in enumerate(manifest["critic_layers"])
        ]
    layout = InputLayout({key: (int(span[0]), int(span[1])) for key, span in manifest["observation"].items()})
    return GoalConditionedActorCritic(actor, mean, critics, layout)


def network_from_checkpoint(model_zip: Path) -> GoalConditionedActorCritic:
    """The actor-critic of a stable-baselines3 SAC checkpoint."""
    from stable_baselines3 import SAC

    from models.pushing.train import make_vec_env

    env = make_vec_env(seed=0)  # SB3 rebuilds the hindsight buffer on load, which needs the env
    try:
        return GoalConditionedActorCritic.from_sb3(SAC.load(model_zip, env=env, device="cpu"))
    finally:
        env.close()


def export_checkpoint(checkpoint_dir: Path, out_dir: Path = PRETRAINED_DIR) -> Path:
    """Export a training checkpoint as the shipped artifact (weights and manifest)."""
    from models.training import CHECKPOINT_MODEL, RunRecord, read_state

    state = read_state(checkpoint_dir)
    training = {key: state[key] for key in ("steps", "total_steps", "seed", "hyperparameters", "wall_seconds")}
    training["segments"] = RunRecord.resumed(state).segments
    training["last_episodes"] = state["history"][-1] if state["history"] else None
    return export_network(network_from_checkpoint(checkpoint_dir / CHECKPOINT_MODEL), out_dir, training)
