"""A tiny SAC + HER run on the pushing task: checkpoints, resume, export, and the library loader."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from backend.envs.pushing import PlanarPushEnv, PushingConfig, sample_goals
from models.artifacts import ArtifactError
from models.pushing.artifact import (
    export_checkpoint,
    load_network,
    read_manifest,
    write_evaluation,
)
from models.pushing.library import GoalLibrary
from models.pushing.train import SACHyperparameters, TrainConfig, train
from models.training import read_state

TINY = SACHyperparameters(learning_starts=100, buffer_size=1000, batch_size=16, net_arch=(32, 32))


def tiny_config(checkpoint_dir, total_steps: int, resume: bool = False) -> TrainConfig:
    return TrainConfig(
        total_steps=total_steps,
        seed=3,
        checkpoint_dir=checkpoint_dir,
        checkpoint_every=100,
        resume=resume,
        progress=False,
        hyper=TINY,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    config = tiny_config(tmp_path_factory.mktemp("checkpoints"), 200)
    return config, train(config)


def test_checkpoints_record_progress(trained):
    config, model = trained
    state = read_state(config.checkpoint_dir)
    assert state["steps"] == model.num_timesteps == 200
    assert [entry["steps"] for entry in state["history"]] == [100, 200]
    assert state["history"][-1]["episodes"] == 200 // PushingConfig().horizon
    assert not list(config.checkpoint_dir.glob("tmp_*"))


def test_resume_continues_to_the_new_total(trained, tmp_path):
    config, _ = trained
    copy = tmp_path / "resumed"
    shutil.copytree(config.checkpoint_dir, copy)
    model = train(tiny_config(copy, 300, resume=True))
    assert model.num_timesteps == 300
    assert model.replay_buffer.size() == 300
    state = read_state(copy)
    assert [entry["steps"] for entry in state["history"]] == [100, 200, 300]
    assert state["segments"] == [
        {"from_steps": 0, "n_envs": 1, "total_steps": 200},
        {"from_steps": 200, "n_envs": 1, "total_steps": 300},
    ]


def torch_reference(model, obs: dict, goals: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The SB3 networks themselves: the actor for each goal, min of the twin critics for each goal x action."""
    n, k = goals.shape[0], actions.shape[0]
    batch = {key: torch.as_tensor(np.repeat(value[None], n, axis=0)) for key, value in obs.items()}
    batch["desired_goal"] = torch.as_tensor(goals, dtype=torch.float32)
    with torch.no_grad():
        pi = model.policy.actor(batch, deterministic=True).numpy()
        pairs = {key: value.repeat_interleave(k, dim=0) for key, value in batch.items()}
        q1, q2 = model.policy.critic(pairs, torch.as_tensor(np.tile(actions, (n, 1)), dtype=torch.float32))
    return pi, torch.minimum(q1, q2).numpy().reshape(n, k)


def test_export_loads_through_the_library_loader(trained, tmp_path, rng):
    config, model = trained
    out = tmp_path / "artifact"
    export_checkpoint(config.checkpoint_dir, out)
    manifest = read_manifest(out)
    assert manifest["training"]["steps"] == 200
    assert manifest["observation"] == {"achieved_goal": [0, 2], "desired_goal": [2, 4], "observation": [4, 10]}
    library = GoalLibrary(load_network(out), sample_goals(rng, 9))
    env = PlanarPushEnv()
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        actions = rng.uniform(-1, 1, size=(13, 2))
        pi, q = torch_reference(model, obs, library.goals, actions)
        np.testing.assert_allclose(library.actions(obs), pi, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(library.q(obs, actions), q, rtol=1e-5, atol=1e-5)


def test_library_ignores_the_observed_goal(trained, tmp_path, rng):
    config, _ = trained
    out = tmp_path / "artifact"
    export_checkpoint(config.checkpoint_dir, out)
    library = GoalLibrary(load_network(out), sample_goals(rng, 4))
    obs, _ = PlanarPushEnv().reset(seed=0)
    other = dict(obs, desired_goal=np.array([0.2, 0.2], dtype=np.float32))
    actions = rng.uniform(-1, 1, size=(5, 2))
    np.testing.assert_array_equal(library.q(obs, actions), library.q(other, actions))
    np.testing.assert_array_equal(library.actions(obs), library.actions(other))


def test_loader_refuses_changed_weights_and_keeps_evaluation(trained, tmp_path):
    config, _ = trained
    out = tmp_path / "artifact"
    export_checkpoint(config.checkpoint_dir, out)
    write_evaluation(out, {"success_rate": 0.5})
    assert read_manifest(out)["evaluation"] == {"success_rate": 0.5}
    weights = out / read_manifest(out)["weights"]
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="sha256"):
        load_network(out)


def test_loader_names_the_command_when_nothing_is_shipped(tmp_path):
    with pytest.raises(ArtifactError, match="interject train pushing"):
        load_network(tmp_path)
