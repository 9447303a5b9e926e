"""The goal-conditioned SAC actor and twin critics in numpy, evaluated for N goal hypotheses in batched calls.

SB3's ``MultiInputPolicy`` flattens the goal env's observation dict (keys in the order of the observation
space) into one input vector; the goal (``desired_goal``) is a block of its columns. As in
:mod:`models.mlp`, the first layer of each network splits as ``W1 x = W1_obs obs + W1_goal omega`` (+ ``W1_act a``
for a critic), so for a library of N fixed goals the goal half is computed once, a decision's actor call is
one (N, hidden) pass and its critic call adds the observation, goal and action parts into an (N, K, hidden)
array before the remaining layers. The deterministic SAC action is ``tanh`` of the actor's mean (the action box
is [-1, 1]^d, so SB3 does not rescale it). Q is the minimum of the twin critics: that is the value SAC's actor
and its targets are trained against, and the lower estimate is the less over-optimistic one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from models.mlp import DenseLayer, NetworkFormatError

GOAL_KEY = "desired_goal"


@dataclass(frozen=True)
class InputLayout:
    """Where each observation key lies in the flattened network input: ``key -> (start, stop)``."""

    columns: dict[str, tuple[int, int]]

    @property
    def size(self) -> int:
        return max(stop for _, stop in self.columns.values())

    @property
    def goal_columns(self) -> np.ndarray:
        start, stop = self.columns[GOAL_KEY]
        return np.arange(start, stop)

    @property
    def observation_columns(self) -> np.ndarray:
        return np.setdiff1d(np.arange(self.size), self.goal_columns)

    def flatten(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The full input vector of an observation dict, in the network's column order."""
        x = np.empty(self.size, dtype=np.float32)
        for key, (start, stop) in self.columns.items():
            x[start:stop] = np.asarray(obs[key], dtype=np.float32).reshape(-1)
        return x

    def visible(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The columns the robot sees (everything but the goal), whatever goal ``obs`` holds."""
        x = np.empty(self.size, dtype=np.float32)
        for key, (start, stop) in self.columns.items():
            x[start:stop] = 0.0 if key == GOAL_KEY else np.asarray(obs[key], dtype=np.float32).reshape(-1)
        return x[self.observation_columns]


def _split_first(layer: DenseLayer, obs_cols: np.ndarray, goal_cols: np.ndarray, extra: int = 0):
    weight = layer.weight
    w_obs = np.ascontiguousarray(weight[:, obs_cols].T)
    w_goal = np.ascontiguousarray(weight[:, goal_cols].T)
    w_extra = np.ascontiguousarray(weight[:, weight.shape[1] - extra :].T) if extra else None
    return w_obs, w_goal, w_extra


def _mlp_rest(hidden: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    for weight_t, bias in layers:
        np.maximum(hidden, 0.0, out=hidden)
        hidden = hidden @ weight_t + bias
    return hidden


class GoalConditionedActorCritic:
    """A SAC actor (ReLU MLP, then a mean head) and twin ReLU critics over ``[input, action]``.

    :param actor: the actor's hidden layers (``latent_pi``); the first takes the flattened observation.
    :param mean: the actor's mean head; the action is ``tanh`` of it.
    :param critics: each critic's layers (first takes ``[input, action]``, last has one output).
    :param layout: the columns of the flattened observation.
    """

    def __init__(
        self, actor: list[DenseLayer], mean: DenseLayer, critics: list[list[DenseLayer]], layout: InputLayout
    ) -> None:
        if not actor or not critics:
            raise NetworkFormatError("an actor-critic needs actor layers and at least one critic")
        size = layout.size
        self.action_dim = mean.weight.shape[0]
        if actor[0].weight.shape[1] != size:
            raise NetworkFormatError(f"the actor takes {actor[0].weight.shape[1]} inputs, the layout has {size}")
        for critic in critics:
            if critic[0].weight.shape[1] != size + self.action_dim or critic[-1].weight.shape[0] != 1:
                raise NetworkFormatError("each critic must take [input, action] and return one value")
        as32 = [DenseLayer(np.asarray(x.weight, np.float32), np.asarray(x.bias, np.float32)) for x in actor]
        self.actor_layers = as32
        self.mean_layer = DenseLayer(np.asarray(mean.weight, np.float32), np.asarray(mean.bias, np.float32))
        self.critic_layers = [
            [DenseLayer(np.asarray(x.weight, np.float32), np.asarray(x.bias, np.float32)) for x in critic]
            for critic in critics
        ]
        self.layout = layout
        obs_cols, goal_cols = layout.observation_columns, layout.goal_columns
        self._actor_first = _split_first(self.actor_layers[0], obs_cols, goal_cols)
        self._actor_rest = [(np.ascontiguousarray(x.weight.T), x.bias) for x in [*self.actor_layers[1:]]]
        self._mean = (np.ascontiguousarray(self.mean_layer.weight.T), self.mean_layer.bias)
        self._critic_first = [_split_first(c[0], obs_cols, goal_cols, self.action_dim) for c in self.critic_layers]
        self._critic_rest = [[(np.ascontiguousarray(x.weight.T), x.bias) for x in c[1:]] for c in self.critic_layers]

    @property
    def goal_dim(self) -> int:
        return self.layout.goal_columns.size

    @property
    def visible_dim(self) -> int:
        return self.layout.observation_columns.size

    def goal_features(self, goals: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The goal half of every first layer plus its bias, for N goals: actor (N, H), each critic (N, H)."""
        goals = np.asarray(goals, dtype=np.float32)
        if goals.ndim != 2 or goals.shape[1] != self.goal_dim:
            raise NetworkFormatError(f"goals must be (N, {self.goal_dim}), got {goals.shape}")
        actor = goals @ self._actor_first[1] + self.actor_layers[0].bias
        critics = [
            goals @ first[1] + c[0].bias for first, c in zip(self._critic_first, self.critic_layers, strict=True)
        ]
        return actor, critics

    def actions_from_features(self, visible: np.ndarray, actor_features: np.ndarray) -> np.ndarray:
        """The deterministic action pi(s; omega_n) of each of N goals (N, d)."""
        hidden = actor_features + self._check_visible(visible) @ self._actor_first[0]
        hidden = _mlp_rest(hidden, [*self._actor_rest, self._mean])
        return np.tanh(hidden)

    def q_from_features(
        self, visible: np.ndarray, critic_features: list[np.ndarray], actions: np.ndarray
    ) -> np.ndarray:
        """min over the twin critics of Q(s, a_k; omega_n) for N goals and K actions (N, K)."""
        visible = self._check_visible(visible)
        actions = np.asarray(actions, dtype=np.float32)
        if actions.ndim != 2 or actions.shape[1] != self.action_dim:
            raise NetworkFormatError(f"actions must be (K, {self.action_dim}), got {actions.shape}")
        n, k = critic_features[0].shape[0], actions.shape[0]
        best = None
        for first, rest, features in zip(self._critic_first, self._critic_rest, critic_features, strict=True):
            w_obs, _, w_act = first
            hidden = (features + visible @ w_obs)[:, None, :] + (actions @ w_act)[None, :, :]
            q = _mlp_rest(hidden.reshape(n * k, -1), rest).reshape(n, k)
            best = q if best is None else np.minimum(best, q)
        if best is None:
            raise NetworkFormatError("the network has no critic")
        return best

    def _check_visible(self, visible: np.ndarray) -> np.ndarray:
        visible = np.asarray(visible, dtype=np.float32).reshape(-1)
        if visible.shape[0] != self.visible_dim:
            raise NetworkFormatError(f"the visible observation has {self.visible_dim} entries, got {visible.shape[0]}")
        return visible

    @classmethod
    def from_sb3(cls, model: Any) -> GoalConditionedActorCritic:
        """Read a stable-baselines3 SAC with ``MultiInputPolicy`` (flattening extractor) over a goal env."""
        import torch

        def dense(modules) -> list[DenseLayer]:
            layers = []
            for module in modules:
                if isinstance(module, torch.nn.Linear):
                    weight = module.weight.detach().cpu().numpy()
                    layers.append(DenseLayer(weight, module.bias.detach().cpu().numpy()))
                elif not isinstance(module, torch.nn.ReLU):
                    raise NetworkFormatError(f"unsupported layer {type(module).__name__}; expected Linear and ReLU")
            return layers

        columns, start = {}, 0
        for key, space in model.observation_space.spaces.items():
            size = int(np.prod(space.shape))
            columns[key] = (start, start + size)
            start += size
        actor = model.policy.actor
        if getattr(actor, "use_sde", False):
            raise NetworkFormatError("gSDE actors are not supported")
        critics = [dense(q_net) for q_net in model.policy.critic.q_networks]
        return cls(dense(actor.latent_pi), dense([actor.mu])[0], critics, InputLayout(columns))
