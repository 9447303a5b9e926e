"""A task-conditioned Q-network evaluated for N task hypotheses in one batched call.

The networks are stable-baselines3 DQN Q-networks (Linear-ReLU-...-Linear) whose input is the observation
concatenated with a task encoding, ``x = [obs; omega]``. For a library of N fixed hypotheses the first layer
splits as ``W1 x = W1_obs obs + W1_task omega``: the task half is computed once when the library is built, so
a decision costs one (hidden,) product for the observation and the remaining layers for the N rows. The
numpy path is what the server and the sweeps use; :meth:`TaskConditionedMLP.torch_q_values` evaluates the
same weights through torch, the reference the fast path is tested against.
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
    """A ReLU MLP ``Q([obs; omega]) -> (A,)`` with the input split at ``obs_dim``.

    :param layers: dense layers in order; ReLU between them, none after the last.
    :param obs_dim: length of the observation part of the input; the rest is the task encoding.
    """

    def __init__(self, layers: list[DenseLayer], obs_dim: int) -> None:
        if not layers:
            raise NetworkFormatError("a network needs at least one layer")
        in_dim = layers[0].weight.shape[1]
        if not 0 < obs_dim < in_dim:
            raise NetworkFormatError(f"obs_dim must lie in (0, {in_dim}), got {obs_dim}")
        for before, after in itertools.pairwise(layers):
            if after.weight.shape[1] != before.weight.shape[0]:
                raise NetworkFormatError("consecutive layers do not fit together")
        self.layers = [
            DenseLayer(np.ascontiguousarray(layer.weight, np.float32), layer.bias.astype(np.float32))
            for layer in layers
        ]
        self.obs_dim = obs_dim
        first = self.layers[0].weight
        self._w_obs = np.ascontiguousarray(first[:, :obs_dim].T)
        self._w_task = np.ascontiguousarray(first[:, obs_dim:].T)
        self._later = [(np.ascontiguousarray(layer.weight.T), layer.bias) for layer in self.layers[1:]]

    @property
    def task_dim(self) -> int:
        """Length of the task encoding."""
        return self.layers[0].weight.shape[1] - self.obs_dim

    @property
    def n_actions(self) -> int:
        return self.layers[-1].weight.shape[0]

    @classmethod
    def from_sb3(cls, model: Any, obs_dim: int) -> TaskConditionedMLP:
        """Read the Q-network of a stable-baselines3 DQN (its ``q_net.q_net`` Sequential)."""
        import torch

        layers = []
        for module in model.q_net.q_net:
            if isinstance(module, torch.nn.Linear):
                layers.append(DenseLayer(module.weight.detach().cpu().numpy(), module.bias.detach().cpu().numpy()))
            elif not isinstance(module, torch.nn.ReLU):
                raise NetworkFormatError(f"unsupported layer {type(module).__name__}; expected Linear and ReLU")
        return cls(layers, obs_dim)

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
        """The reference path: the full input ``[obs; omega]`` for every task through torch, float32."""
        import torch

        tasks = np.asarray(tasks, dtype=np.float32)
        obs = np.asarray(obs, dtype=np.float32).reshape(1, -1).repeat(tasks.shape[0], axis=0)
        x = torch.from_numpy(np.concatenate([obs, tasks], axis=1))
        with torch.no_grad():
            for k, layer in enumerate(self.layers):
                x = torch.nn.functional.linear(x, torch.from_numpy(layer.weight), torch.from_numpy(layer.bias))
                if k < len(self.layers) - 1:
                    x = torch.relu(x)
        return x.numpy()


class BoundLibrary:
    """A :class:`backend.agent.HypothesisLibrary`: a task-conditioned network bound to N task encodings."""

    def __init__(self, network: TaskConditionedMLP, tasks: np.ndarray) -> None:
        self.network = network
        self.tasks = np.asarray(tasks, dtype=np.float32)
        self._features = network.task_features(self.tasks)

    @property
    def n_hypotheses(self) -> int:
        return self.tasks.shape[0]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q[N, A] (float64 for the querying core) at one observation."""
        return self.network.q_from_features(obs, self._features).astype(np.float64)
