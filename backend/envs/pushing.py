"""Planar block pushing: a disc pusher pushes a disc block to a goal on the table that only the expert knows.

The paper's third experiment uses Fetch push (gymnasium-robotics, MuJoCo). On this machine SAC with hindsight
relabelling on Fetch push trains at about 32 steps/s, so the million-odd steps it needs are out of reach
(``analysis/results/pushing/README.md`` has the measurements). This task keeps Fetch push's structure at a
fraction of the cost: an end effector moved by a continuous 2-D displacement command, a block it can only move
by pushing, a goal on the table drawn from a prior (the hidden task omega), success when the block is within a
radius of the goal, a fixed horizon, and a goal-env observation (``observation``, ``achieved_goal`` = the
block, ``desired_goal`` = the goal) so that SB3's hindsight replay buffer can relabel goals.

The reward is FetchPushDense's, minus the block-to-goal distance, in decimetres (``reward_scale``): Fetch's
sparse reward (0 at the goal, -1 elsewhere) gave no success after 20,000 SAC + HER steps here (results README),
and the dense one is a function of the block and the goal only, so hindsight relabelling still applies.

Physics is quasi-static: the pusher moves by the commanded displacement (clipped to the table); if it then
overlaps the block, the block is pushed out along the line of centres until the discs touch; the block stays
on the table, and if the table edge stops it the pusher is held back at contact. A step never moves the
pusher further than the sum of the radii, so it cannot pass through the block.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from backend.envs.errors import TaskError


@dataclass(frozen=True)
class PushingConfig:
    """Geometry and timing of the planar pushing task (lengths in metres)."""

    table_half: float = 0.25  # [m] the table is [-table_half, table_half]^2
    pusher_radius: float = 0.02  # [m]
    block_radius: float = 0.03  # [m]
    max_step: float = 0.03  # [m] displacement of the pusher for an action of 1 on an axis
    success_radius: float = 0.04  # [m] block-to-goal distance counted as success
    goal_half: float = 0.2  # [m] the goal prior is uniform over [-goal_half, goal_half]^2
    block_half: float = 0.15  # [m] the block starts uniform over [-block_half, block_half]^2
    pusher_start_max: float = 0.1  # [m] the pusher starts at most this far from the block's centre
    horizon: int = 30  # [steps] per episode
    reward: str = "dense"  # "dense": -reward_scale * distance; "sparse": Fetch's 0 at the goal, -1 elsewhere
    reward_scale: float = 10.0  # [1/m] of the dense reward (distance in decimetres)
    gamma: float = 0.95  # discount the critic is trained with (the Q scale depends on it)

    def __post_init__(self) -> None:
        if self.max_step >= self.pusher_radius + self.block_radius:
            raise TaskError("max_step must be below the sum of the radii, or the pusher could pass the block")
        if self.goal_half > self.table_half - self.block_radius:
            raise TaskError("goals must lie where the block can reach")
        if self.reward not in ("dense", "sparse"):
            raise TaskError(f"reward must be 'dense' or 'sparse', got {self.reward!r}")


OBSERVATION_SIZE = 6  # pusher (2), block (2), block - pusher (2)
GOAL_SIZE = 2
ACTION_SIZE = 2


def sample_goals(rng: np.random.Generator, n: int, config: PushingConfig | None = None) -> np.ndarray:
    """``n`` goals from the prior: uniform over the goal square, shape (n, 2)."""
    config = config or PushingConfig()
    return rng.uniform(-config.goal_half, config.goal_half, size=(n, GOAL_SIZE))


def goal_reached(achieved: np.ndarray, desired: np.ndarray, success_radius: float) -> np.ndarray:
    """Whether each block position lies within ``success_radius`` of its goal (broadcasts over leading axes)."""
    return np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1) < success_radius


def push_step(
    pusher: np.ndarray, block: np.ndarray, action: np.ndarray, config: PushingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """One quasi-static step (module docstring): the new pusher and block positions."""
    limit_p = config.table_half - config.pusher_radius
    limit_b = config.table_half - config.block_radius
    contact = config.pusher_radius + config.block_radius
    move = np.clip(np.asarray(action, dtype=float), -1.0, 1.0) * config.max_step
    new_pusher = np.clip(pusher + move, -limit_p, limit_p)
    new_block = block.copy()
    offset = block - new_pusher
    distance = float(np.linalg.norm(offset))
    if distance < contact:
        direction = offset / distance if distance > 1e-12 else move / max(float(np.linalg.norm(move)), 1e-12)
        new_block = np.clip(new_pusher + contact * direction, -limit_b, limit_b)
        back = new_pusher - new_block
        gap = float(np.linalg.norm(back))
        if gap < contact:
            new_pusher = new_block + contact * (back / gap if gap > 1e-12 else -direction)
    return new_pusher, new_block


class PlanarPushEnv(gym.Env):
    """The planar pushing task as a gymnasium goal env (module docstring).

    ``reset(options={"goal": g})`` fixes the goal; otherwise it is drawn from the prior. ``info`` carries
    ``is_success`` (the block within the success radius of the goal) as Fetch's does.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, config: PushingConfig | None = None) -> None:
        self.config = config or PushingConfig()
        half = self.config.table_half
        box = spaces.Box(-2 * half, 2 * half, shape=(OBSERVATION_SIZE,), dtype=np.float32)
        goal_box = spaces.Box(-half, half, shape=(GOAL_SIZE,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": goal_box, "desired_goal": goal_box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
        self.pusher = np.zeros(2)
        self.block = np.zeros(2)
        self.goal = np.zeros(2)
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        config = self.config
        goal = (options or {}).get("goal")
        if goal is not None:
            goal = np.asarray(goal, dtype=float)
            if goal.shape != (GOAL_SIZE,) or np.any(np.abs(goal) > config.goal_half + 1e-9):
                raise TaskError(f"a goal is a point of [-{config.goal_half}, {config.goal_half}]^2, got {goal}")
            self.goal = goal
        else:
            self.goal = sample_goals(rng, 1, config)[0]
        while True:  # as Fetch: never start with the block already at the goal
            self.block = rng.uniform(-config.block_half, config.block_half, size=2)
            if not goal_reached(self.block, self.goal, config.success_radius):
                break
        contact = config.pusher_radius + config.block_radius
        limit_p = config.table_half - config.pusher_radius
        while True:
            angle = rng.uniform(0.0, 2 * np.pi)
            radius = rng.uniform(contact + 0.005, config.pusher_start_max)
            self.pusher = self.block + radius * np.array([np.cos(angle), np.sin(angle)])
            if np.all(np.abs(self.pusher) <= limit_p):
                break
        self.steps = 0
        return self._observation(), self._info()

    def step(self, action):
        self.pusher, self.block = push_step(self.pusher, self.block, action, self.config)
        self.steps += 1
        reward = float(self.compute_reward(self.block, self.goal, {}))
        truncated = self.steps >= self.config.horizon
        return self._observation(), reward, False, truncated, self._info()

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """The reward of block position(s) and goal(s), vectorised for hindsight relabelling (module docstring)."""
        if self.config.reward == "sparse":
            return -(~goal_reached(achieved_goal, desired_goal, self.config.success_radius)).astype(np.float32)
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return (-self.config.reward_scale * distance).astype(np.float32)

    def state(self) -> dict[str, list[float]]:
        """Positions, for logging and plotting."""
        return {"pusher": self.pusher.tolist(), "block": self.block.tolist(), "goal": self.goal.tolist()}

    def config_dict(self) -> dict[str, float]:
        """The configuration as plain data (for manifests)."""
        return asdict(self.config)

    def _observation(self) -> dict[str, np.ndarray]:
        observation = np.concatenate([self.pusher, self.block, self.block - self.pusher]).astype(np.float32)
        return {
            "observation": observation,
            "achieved_goal": self.block.astype(np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def _info(self) -> dict[str, Any]:
        return {"is_success": bool(goal_reached(self.block, self.goal, self.config.success_radius))}
