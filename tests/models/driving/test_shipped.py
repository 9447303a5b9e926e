"""The shipped driving artifact: present, sha256 as its manifest says, and in the layout the env produces."""

from __future__ import annotations

import numpy as np

from backend.envs.highway import InterjectHighwayEnv
from backend.envs.tasks import DEFAULT_PRIOR, ENCODING_SIZE, sample_tasks
from models.artifacts import sha256_of
from models.driving.artifact import PRETRAINED_DIR, load_network, load_task_prior, read_manifest
from models.mlp import BoundLibrary


def test_shipped_weights_match_their_manifest():
    manifest = read_manifest()
    assert sha256_of(PRETRAINED_DIR / manifest["weights"]) == manifest["sha256"]
    assert manifest["training"]["steps"] > 0
    assert manifest["observation"]["task_encoding"][1] - manifest["observation"]["task_encoding"][0] == ENCODING_SIZE


def test_the_default_prior_is_the_shipped_networks():
    """Code without a network at hand (bots, the analysis of stated preferences) uses DEFAULT_PRIOR: it must be
    the prior the shipped network was trained on."""
    assert load_task_prior() is DEFAULT_PRIOR


def test_shipped_network_gives_q_for_every_hypothesis_of_a_real_observation(rng):
    network = load_network()
    env = InterjectHighwayEnv(conditioned=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (network.input_dim,)
    library = BoundLibrary(network, np.stack([t.encode() for t in sample_tasks(rng, 313)]))
    q = library.q_values(obs)
    assert q.shape == (313, 5)
    assert np.all(np.isfinite(q))


def test_the_shipped_evaluation_meets_the_issue_bars_and_is_the_committed_one():
    """Held-out evaluation (``interject evaluate driving --write-manifest``): under 10% crashes, and each
    policy beats the other tasks' policies on its own task for at least 80% of the 200 held-out tasks."""
    import json

    evaluation = read_manifest()["evaluation"]
    assert evaluation["n_tasks"] == 200
    assert evaluation["crash_rate"] < 0.10
    assert evaluation["specific_fraction"] >= 0.80
    committed = PRETRAINED_DIR.parents[2] / "analysis" / "results" / "driving" / "evaluation" / "summary.json"
    assert json.loads(committed.read_text()) == evaluation


def test_the_v1_network_behind_the_v1_results_is_kept_intact():
    v1 = PRETRAINED_DIR.parent / "driving_v1"
    manifest = read_manifest(v1)
    assert sha256_of(v1 / manifest["weights"]) == manifest["sha256"]
    assert load_task_prior(v1).name == "v1"


def test_the_shipped_people_model_is_independent_of_the_robots_and_refused_as_its_library():
    """The people model (``models/pretrained/driving_people``) answers for simulated people under
    ``model=people_q``: another seed and other hyperparameters than the robot's network, its own sha256, and a
    manifest role that every loader of the robot's library refuses."""
    import pytest

    from models.driving.artifact import PEOPLE_DIR, WrongRoleError

    people = read_manifest(PEOPLE_DIR, "people")
    robot = read_manifest()
    assert people["role"] == "people"
    assert sha256_of(PEOPLE_DIR / people["weights"]) == people["sha256"] != robot["sha256"]
    assert people["training"]["seed"] != robot["training"]["seed"]
    different = {
        key
        for key, value in people["training"]["hyperparameters"].items()
        if robot["training"]["hyperparameters"].get(key) != value
    }
    assert {"net_arch", "learning_rate", "batch_size", "target_update_interval"} <= different
    assert load_task_prior(PEOPLE_DIR, "people") is load_task_prior()
    with pytest.raises(WrongRoleError, match="people network"):
        load_network(PEOPLE_DIR)
    network = load_network(PEOPLE_DIR, "people")
    env = InterjectHighwayEnv(conditioned=True)
    obs, _ = env.reset(seed=3)
    q = BoundLibrary(network, np.stack([t.encode() for t in sample_tasks(np.random.default_rng(0), 8)])).q_values(obs)
    assert q.shape == (8, 5) and np.all(np.isfinite(q))
