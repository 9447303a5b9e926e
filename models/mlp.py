"""A task-conditioned Q-network evaluated for N task hypotheses in one batched call.

The networks are stable-baselines3 DQN Q-networks (Linear-ReLU-...-Linear) whose input holds the task
encoding omega in a block of columns (``task_start`` to ``task_start + task_dim``) and the observation in the
others. For a library of N fixed hypotheses the first layer splits as ``W1 x = W1_obs obs + W1_task omega``:
the task half is computed once when the library is built, so a decision costs one (hidden,) product for the
observation and the remaining layers for the N rows. The numpy path is what the server and the sweeps use;
:meth:`TaskConditionedMLP.torch_q_values` evaluates the same weights through torch, the reference the fast
path is tested against.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np


class NetworkFormatError(ValueError):
    """A network does not have the Linear-ReLU layout this loader understands."""


@dataclass(frozen=True)
class DenseLayer:
    """``y = x @ weight.T + bias`` (float32, torch's layout: weight is (out, in))."""

    weight: np.ndarray
    bias: np.ndarray


class TaskConditionedMLP:
    """A ReLU MLP over inputs that hold a task encoding in columns ``task_start : task_start + task_dim``.

    :param layers: dense layers in order; ReLU between them, none after the last.
    :param task_start: first input column of the task encoding.
    :param task_dim: length of the task encoding; every other input column is the observation.
    """

    def __init__(self, layers: list[DenseLayer], task_start: int, task_dim: int) -> None:
        if not layers:
            raise NetworkFormatError("a network needs at least one layer")
        in_dim = layers[0].weight.shape[1]
        if task_dim < 1 or task_start < 0 or task_start + task_dim > in_dim or task_dim == in_dim:
            raise NetworkFormatError(f"task columns [{task_start}, {task_start + task_dim}) do not fit {in_dim} inputs")
        for before, after in itertools.pairwise(layers):
            if after.weight.shape[1] != before.weight.shape[0]:
                raise NetworkFormatError("consecutive layers do not fit together")
        self.layers = [
            DenseLayer(np.ascontiguousarray(layer.weight, np.float32), layer.bias.astype(np.float32))
            for layer in layers
        ]
        self.task_start = task_start
        self.task_columns = np.arange(task_start, task_start + task_dim)
        self.obs_columns = np.setdiff1d(np.arange(in_dim), self.task_columns)
        first = self.layers[0].weight
        self._w_obs = np.ascontiguousarray(first[:, self.obs_columns].T)
        self._w_task = np.ascontiguousarray(first[:, self.task_columns].T)
        self._later = [(np.ascontiguousarray(layer.weight.T), layer.bias) for layer in self.layers[1:]]

    @property
    def task_dim(self) -> int:
        """Length of the task encoding."""
        return self.task_columns.size

    @property
    def obs_dim(self) -> int:
        """Number of observation columns of the input."""
        return self.obs_columns.size

    @property
    def input_dim(self) -> int:
        return self.layers[0].weight.shape[1]

    def observation_part(self, full_input: np.ndarray) -> np.ndarray:
        """The observation columns of a full network input (whatever task encoding it holds)."""
        full_input = np.asarray(full_input, dtype=np.float32).reshape(-1)
        if full_input.shape[0] != self.input_dim:
            raise NetworkFormatError(f"a full input has {self.input_dim} entries, got {full_input.shape[0]}")
        return full_input[self.obs_columns]

    def full_inputs(self, obs: np.ndarray, tasks: np.ndarray) -> np.ndarray:
        """Full network inputs (N, input_dim) for one observation and N task encodings."""
        tasks = np.asarray(tasks, dtype=np.float32)
        x = np.empty((tasks.shape[0], self.input_dim), dtype=np.float32)
        x[:, self.obs_columns] = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        x[:, self.task_columns] = tasks
        return x

    @property
    def n_actions(self) -> int:
        return self.layers[-1].weight.shape[0]

    @classmethod
    def from_sb3(cls, model: Any, task_start: int, task_dim: int) -> TaskConditionedMLP:
        """Read the Q-network of a stable-baselines3 DQN (its ``q_net.q_net`` Sequential)."""
        import torch

        layers = []
        for module in model.q_net.q_net:
            if isinstance(module, torch.nn.Linear):
                layers.append(DenseLayer(module.weight.detach().cpu().numpy(), module.bias.detach().cpu().numpy()))
            elif not isinstance(module, torch.nn.ReLU):
                raise NetworkFormatError(f"unsupported layer {type(module).__name__}; expected Linear and ReLU")
        return cls(layers, task_start, task_dim)

    def task_features(self, tasks: np.ndarray) -> np.ndarray:
        """The task half of the first layer plus its bias, for N task encodings (N, hidden)."""
        tasks = np.asarray(tasks, dtype=np.float32)
        if tasks.ndim != 2 or tasks.shape[1] != self.task_dim:
            raise NetworkFormatError(f"tasks must be (N, {self.task_dim}), got {tasks.shape}")
        return tasks @ self._w_task + self.layers[0].bias

    def q_from_features(self, obs: np.ndarray, task_features: np.ndarray) -> np.ndarray:
        """Q[N, A] at one observation, given :meth:`task_features` of the N hypotheses."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.shape[0] != self.obs_dim:
            raise NetworkFormatError(f"observation must have {self.obs_dim} entries, got {obs.shape[0]}")
        hidden = task_features + obs @ self._w_obs
        for weight_t, bias in self._later:
            np.maximum(hidden, 0.0, out=hidden)
            hidden = hidden @ weight_t + bias
        return hidden

    def q_values(self, obs: np.ndarray, tasks: np.ndarray) -> np.ndarray:
        """Q[N, A] for one observation and N task encodings."""
        return self.q_from_features(obs, self.task_features(tasks))

    def torch_q_values(self, obs: np.ndarray, tasks: np.ndarray) -> np.ndarray:
        """The reference path: the full input of every task through torch, float32."""
        import torch

        x = torch.from_numpy(self.full_inputs(obs, tasks))
        with torch.no_grad():
            for k, layer in enumerate(self.layers):
                x = torch.nn.functional.linear(x, torch.from_numpy(layer.weight), torch.from_numpy(layer.bias))
                if k < len(self.layers) - 1:
                    x = torch.relu(x)
        return x.numpy()


class BoundLibrary:
    """A :class:`backend.agent.HypothesisLibrary`: a task-conditioned network bound to N task encodings.

    Observations are full network inputs (the env's task-conditioned observation); their own task columns
    are replaced by each hypothesis's encoding.
    """

    def __init__(self, network: TaskConditionedMLP, tasks: np.ndarray) -> None:
        self.network = network
        self.tasks = np.asarray(tasks, dtype=np.float32)
        self._features = network.task_features(self.tasks)

    @property
    def n_hypotheses(self) -> int:
        return self.tasks.shape[0]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q[N, A] (float64 for the querying core) at one full observation."""
        return self.network.q_from_features(self.network.observation_part(obs), self._features).astype(np.float64)
