"""The batched task-conditioned network equals the torch reference and the stable-baselines3 network."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import DQN

from backend.agent import OnlineAgent
from backend.querying import EVOIStrategy
from models.mlp import BoundLibrary, DenseLayer, NetworkFormatError, TaskConditionedMLP

OBS_DIM, TASK_DIM, N_ACTIONS = 6, 3, 5
TASK_START = 4  # the task block sits inside the input, as in the driving env's observation


def random_network(rng: np.random.Generator) -> TaskConditionedMLP:
    sizes = [OBS_DIM + TASK_DIM, 32, 16, N_ACTIONS]
    layers = [
        DenseLayer((rng.normal(size=(o, i)) / np.sqrt(i)).astype(np.float32), rng.normal(size=o).astype(np.float32))
        for i, o in itertools.pairwise(sizes)
    ]
    return TaskConditionedMLP(layers, TASK_START, TASK_DIM)


def test_split_first_layer_equals_the_full_forward_pass(rng):
    network = random_network(rng)
    tasks = rng.normal(size=(50, TASK_DIM))
    obs = rng.normal(size=OBS_DIM)
    np.testing.assert_allclose(network.q_values(obs, tasks), network.torch_q_values(obs, tasks), rtol=1e-5, atol=1e-5)


def test_reads_a_stable_baselines3_dqn_and_matches_its_q_network(rng):
    space = gym.spaces.Box(-1.0, 1.0, shape=(OBS_DIM + TASK_DIM,), dtype=np.float32)

    class Tiny(gym.Env):
        observation_space = space
        action_space = gym.spaces.Discrete(N_ACTIONS)

        def reset(self, *, seed=None, options=None):
            return np.zeros(OBS_DIM + TASK_DIM, np.float32), {}

        def step(self, action):
            return np.zeros(OBS_DIM + TASK_DIM, np.float32), 0.0, True, False, {}

    model = DQN("MlpPolicy", Tiny(), policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=0)
    network = TaskConditionedMLP.from_sb3(model, TASK_START, TASK_DIM)
    tasks = rng.uniform(-1, 1, size=(7, TASK_DIM)).astype(np.float32)
    obs = rng.uniform(-1, 1, size=OBS_DIM).astype(np.float32)
    inputs = np.empty((7, OBS_DIM + TASK_DIM), np.float32)
    inputs[:, :TASK_START] = obs[:TASK_START]
    inputs[:, TASK_START : TASK_START + TASK_DIM] = tasks
    inputs[:, TASK_START + TASK_DIM :] = obs[TASK_START:]
    with torch.no_grad():
        expected = model.q_net(torch.from_numpy(inputs)).numpy()
    np.testing.assert_allclose(network.q_values(obs, tasks), expected, rtol=1e-5, atol=1e-6)


def test_bound_library_drives_the_agent(rng):
    network = random_network(rng)
    library = BoundLibrary(network, rng.normal(size=(20, TASK_DIM)))
    agent = OnlineAgent(library, EVOIStrategy(0.0), beta=1.0)
    full = rng.normal(size=OBS_DIM + TASK_DIM)
    agent.observe(full)
    assert agent.current_q.shape == (20, N_ACTIONS)
    np.testing.assert_allclose(
        agent.current_q, network.torch_q_values(network.observation_part(full), library.tasks), rtol=1e-5, atol=1e-5
    )
    assert agent.current_q.dtype == np.float64
    assert agent.decide(rng).action in range(N_ACTIONS)


def test_malformed_networks_and_inputs_are_refused(rng):
    network = random_network(rng)
    with pytest.raises(NetworkFormatError):
        network.q_values(np.zeros(OBS_DIM + 1), np.zeros((2, TASK_DIM)))
    with pytest.raises(NetworkFormatError):
        network.task_features(np.zeros((2, TASK_DIM + 1)))
    with pytest.raises(NetworkFormatError):
        TaskConditionedMLP(network.layers, task_start=8, task_dim=3)
    with pytest.raises(NetworkFormatError):
        network.observation_part(np.zeros(OBS_DIM))
    with pytest.raises(NetworkFormatError):
        TaskConditionedMLP([network.layers[0], network.layers[0]], TASK_START, TASK_DIM)
