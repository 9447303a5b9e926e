"""A tiny training run of the driving DQN: checkpoints, resume, export and the artifact loader."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from backend.envs.highway import InterjectHighwayEnv
from backend.envs.tasks import PRIORS, sample_tasks
from models.artifacts import ArtifactError
from models.driving.artifact import load_network, load_task_prior, read_manifest
from models.driving.train import (
    DQNHyperparameters,
    TrainConfig,
    export_checkpoint,
    read_state,
    regroup_replay_buffer,
    train,
)
from models.mlp import BoundLibrary

TINY = DQNHyperparameters(learning_starts=10, buffer_size=500, target_update_interval=10, net_arch=(32, 32))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    checkpoint_dir = tmp_path_factory.mktemp("checkpoints")
    config = TrainConfig(
        total_steps=40, n_envs=1, seed=3, checkpoint_dir=checkpoint_dir, checkpoint_every=20, progress=False, hyper=TINY
    )
    model = train(config)
    return config, model


def test_checkpoints_record_progress(trained):
    config, model = trained
    state = read_state(config.checkpoint_dir)
    assert state["steps"] == model.num_timesteps == 40
    assert [entry["steps"] for entry in state["history"]] == [20, 40]
    assert (config.checkpoint_dir / "model.zip").exists()
    assert (config.checkpoint_dir / "replay_buffer.pkl").exists()
    assert not list(config.checkpoint_dir.glob("tmp_*"))


def _resume_copy(trained, folder, n_envs: int):
    """Resume a copy of the tiny run's checkpoint to 60 steps on ``n_envs`` envs: (model, checkpoint copy)."""
    import shutil

    config, _ = trained
    copy = folder / "resumed"
    shutil.copytree(config.checkpoint_dir, copy)
    resumed = TrainConfig(
        total_steps=60,
        n_envs=n_envs,
        seed=3,
        checkpoint_dir=copy,
        checkpoint_every=20,
        resume=True,
        progress=False,
        hyper=TINY,
    )
    return train(resumed), copy


def test_resume_continues_to_the_new_total(trained, tmp_path):
    model, copy = _resume_copy(trained, tmp_path, n_envs=1)
    assert model.num_timesteps == 60
    assert model.replay_buffer.size() == 60
    assert [entry["steps"] for entry in read_state(copy)["history"]] == [20, 40, 60]


def test_resume_on_more_envs_keeps_every_transition(trained, tmp_path):
    model, copy = _resume_copy(trained, tmp_path, n_envs=2)
    assert model.num_timesteps == 60
    assert model.replay_buffer.n_envs == 2
    assert model.replay_buffer.size() * 2 == 60  # SB3 counts rows of n_envs transitions
    state = read_state(copy)
    assert state["n_envs"] == 2
    assert state["segments"] == [
        {"from_steps": 0, "n_envs": 1, "total_steps": 40},
        {"from_steps": 40, "n_envs": 2, "total_steps": 60},
    ]


def _buffer(rows: int, n_envs: int, stored: int):
    """A stand-in with the attributes of an SB3 ReplayBuffer; transition t has observation t."""
    from types import SimpleNamespace

    observations = np.full((rows, n_envs, 1), -1.0)
    for t in range(stored):
        observations[(t // n_envs) % rows, t % n_envs, 0] = t
    full = stored >= rows * n_envs
    pos = (stored // n_envs) % rows
    return SimpleNamespace(
        buffer_size=rows,
        n_envs=n_envs,
        pos=pos,
        full=full,
        observations=observations,
        next_observations=observations + 0.5,
        actions=np.zeros((rows, n_envs, 1)),
        rewards=np.zeros((rows, n_envs)),
        dones=np.zeros((rows, n_envs)),
        timeouts=np.zeros((rows, n_envs)),
    )


@pytest.mark.parametrize("stored", [6, 12, 17])
def test_regrouping_keeps_transitions_oldest_first(stored):
    buffer = _buffer(rows=12, n_envs=1, stored=stored)
    kept = sorted(v for v in buffer.observations.ravel() if v >= 0)
    regroup_replay_buffer(buffer, 2)
    assert buffer.buffer_size == 6 and buffer.n_envs == 2
    assert buffer.observations.shape == (6, 2, 1)
    layout = buffer.observations.reshape(-1)
    np.testing.assert_array_equal(layout[: len(kept)], kept)  # oldest first
    np.testing.assert_array_equal(buffer.next_observations.reshape(-1)[: len(kept)], np.array(kept) + 0.5)
    assert buffer.full == (len(kept) == 12)
    assert buffer.pos == (0 if buffer.full else len(kept) // 2)


def test_export_loads_through_the_library_loader(trained, tmp_path, rng):
    config, model = trained
    out = tmp_path / "artifact"
    export_checkpoint(config.checkpoint_dir, out)
    manifest = read_manifest(out)
    assert manifest["training"]["steps"] == 40
    assert manifest["layers"] == [[32, 39], [32, 32], [5, 32]]
    network = load_network(out)
    env = InterjectHighwayEnv(conditioned=True)
    obs, _ = env.reset(seed=0)
    tasks = np.stack([t.encode() for t in sample_tasks(rng, 9)])
    library = BoundLibrary(network, tasks)
    import torch

    inputs = np.stack([np.concatenate([obs[:25], task, obs[36:]]) for task in tasks]).astype(np.float32)
    with torch.no_grad():
        expected = model.q_net(torch.from_numpy(inputs)).numpy()
    np.testing.assert_allclose(library.q_values(obs), expected, rtol=1e-5, atol=1e-5)


def test_the_prior_is_recorded_kept_on_resume_and_named_in_the_manifest(trained, tmp_path):
    config, _ = trained
    assert read_state(config.checkpoint_dir)["task_prior"] == "v2"  # the default prior
    assert (
        read_manifest(export_checkpoint(config.checkpoint_dir, tmp_path / "v2").parent)["env_config"]["task_prior"]
        == "v2"
    )
    narrow = dataclasses.replace(config, checkpoint_dir=tmp_path / "narrow", total_steps=20, task_prior="v1")
    train(narrow)
    assert read_state(narrow.checkpoint_dir)["task_prior"] == "v1"
    export_checkpoint(narrow.checkpoint_dir, tmp_path / "v1")
    assert load_task_prior(tmp_path / "v1") is PRIORS["v1"]
    with pytest.raises(ValueError, match="trained on task prior 'v1', not 'v2'"):
        train(dataclasses.replace(narrow, total_steps=40, task_prior="v2", resume=True))


def test_tampered_weights_are_refused(trained, tmp_path):
    config, _ = trained
    out = tmp_path / "artifact"
    export_checkpoint(config.checkpoint_dir, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["sha256"] = "0" * 64
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="sha256"):
        load_network(out)
    with pytest.raises(ArtifactError, match="no driving Q-library"):
        load_network(tmp_path / "nowhere")
