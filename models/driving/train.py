"""Train the task-conditioned driving DQN Q(s, a; omega) with stable-baselines3.

One network for every task instead of the paper's one DQN per task (587 of them): the input is the env's
task-conditioned observation (Kinematics 5 x 5, the task encoding, the last longitudinal command) and omega
is drawn from the task prior (``TrainConfig.task_prior``, one of :data:`backend.envs.tasks.PRIORS`) at every
reset, so a library of N hypotheses is one batched forward pass
(:mod:`models.mlp`). Hyperparameters are the paper's (batch 32, replay 15,000, Adam 5e-4, gamma 0.8, MLP
256 x 256) and, where the paper is silent, highway-env's published DQN recipe that they come from
(learning starts at 200 steps, one gradient step per environment step, target network synced every 50
updates, epsilon decaying over the first 70% of training).

Checkpoints and resume are the shared harness's (:mod:`models.training`); a checkpoint lets a later session
continue with ``--resume``, also on another number of envs. A run from scratch is deterministic for its
seed; after a resume the environment seeds are derived from the seed and the step count, so a resumed run is
deterministic for (seed, checkpoint) but its random draws differ from an uninterrupted run's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from backend.envs.highway import InterjectHighwayEnv
from backend.envs.tasks import DEFAULT_PRIOR, task_prior
from models import training
from models.driving.artifact import Role

if TYPE_CHECKING:
    import gymnasium


@dataclass(frozen=True)
class DQNHyperparameters:
    """The DQN settings (paper, Sec. IV-A; highway-env's recipe where the paper is silent)."""

    learning_rate: float = 5e-4
    """Adam step size."""
    buffer_size: int = 15_000
    """Replay buffer capacity [transitions]."""
    learning_starts: int = 200
    """Environment steps collected before the first gradient step."""
    batch_size: int = 32
    """Transitions per gradient step."""
    gamma: float = 0.8
    """Discount per policy step (1 s)."""
    train_freq: int = 1
    """Environment steps (per env) between gradient steps."""
    gradient_steps: int = 1
    """Gradient steps each time."""
    target_update_interval: int = 50
    """Environment steps between target-network syncs."""
    exploration_fraction: float = 0.7
    """Fraction of the run over which epsilon decays from 1 to its final value."""
    exploration_final_eps: float = 0.05
    """Final epsilon of the epsilon-greedy exploration."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the Q-network."""


PEOPLE_HYPERPARAMETERS = DQNHyperparameters(
    learning_rate=3e-4,
    buffer_size=20_000,
    batch_size=64,
    target_update_interval=200,
    exploration_fraction=0.5,
    net_arch=(128, 128, 128),
)
"""The simulated people's network: an independent Q-function for the Q-based teacher (fair-evidence issue).

It is trained on the same task prior with another seed and deliberately other settings (three narrower layers,
a smaller step, larger batches, slower target syncs, a shorter exploration phase), so that its Q-values are
not a copy of the robot's library: a person simulated from it disagrees with the robot where the two
networks generalise differently, as a real person's values would.
"""

HYPERPARAMETER_SETS = {"paper": DQNHyperparameters(), "people": PEOPLE_HYPERPARAMETERS}
"""Named settings for ``interject train driving --hyper``."""


@dataclass(frozen=True, kw_only=True)
class TrainConfig(training.RunConfig):
    """One training run of the driving Q-library (the harness's options with this run's defaults, and its own)."""

    total_steps: int = 200_000
    checkpoint_dir: Path = Path("models/checkpoints/driving")
    checkpoint_every: int = 10_000
    n_envs: int = 2
    """Parallel environments (subprocesses when more than one)."""
    task_prior: str = DEFAULT_PRIOR.name
    """Name of the task prior omega is drawn from (and encoded with); a resume keeps the checkpoint's."""
    hyper: DQNHyperparameters = field(default_factory=DQNHyperparameters)
    """The DQN settings."""

    def state_fields(self) -> dict[str, object]:
        """What the checkpoint's state records of this run besides the harness's entries."""
        return {
            "seed": self.seed,
            "task_prior": self.task_prior,
            "hyperparameters": training.hyperparameter_record(self.hyper),
        }


def make_training_env(rank: int, seed: int, prior: str = DEFAULT_PRIOR.name):
    """A factory for env ``rank``: fast road, task-conditioned observation, omega from ``prior`` per reset."""

    def build() -> gymnasium.Env:
        from gymnasium.wrappers import RecordEpisodeStatistics

        env = RecordEpisodeStatistics(InterjectHighwayEnv(config={"task_prior": prior}, fast=True, conditioned=True))
        env.reset(seed=seed + 1000 * rank)
        env.action_space.seed(seed + 1000 * rank)
        return env

    return build


def make_vec_env(config: TrainConfig, seed_offset: int):
    """The vectorised training envs, seeded from the run's seed and ``seed_offset`` (the steps done)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    seed = config.seed + seed_offset
    factories = [make_training_env(rank, seed, config.task_prior) for rank in range(config.n_envs)]
    if config.n_envs == 1:
        return DummyVecEnv(factories)
    return SubprocVecEnv(factories, start_method="spawn")


def regroup_replay_buffer(buffer, n_envs: int) -> None:
    """Re-lay an SB3 replay buffer recorded with another number of envs for ``n_envs`` envs, in place.

    SB3 stores transitions as ``[buffer_size // n_envs, n_envs, ...]`` and cannot load a buffer saved with a
    different ``n_envs``; a run that moves to more cores keeps every transition this way. The transitions are
    laid out oldest first, so the regrouped buffer overwrites the oldest ones first, as the original would.
    """
    if buffer.n_envs == n_envs:
        return
    rows = buffer.buffer_size
    stored = rows if buffer.full else buffer.pos
    order = (np.arange(stored) + buffer.pos) % rows if buffer.full else np.arange(stored)
    total = stored * buffer.n_envs
    new_rows = (rows * buffer.n_envs) // n_envs
    keep = min(total, new_rows * n_envs)
    names = ["observations", "next_observations", "actions", "rewards", "dones", "timeouts"]
    for name in names:
        array = getattr(buffer, name, None)
        if array is None:
            continue
        flat = array[order].reshape(total, *array.shape[2:])[total - keep :]
        regrouped = np.zeros((new_rows, n_envs, *array.shape[2:]), dtype=array.dtype)
        regrouped.reshape(new_rows * n_envs, *array.shape[2:])[:keep] = flat
        setattr(buffer, name, regrouped)
    buffer.buffer_size = new_rows
    buffer.n_envs = n_envs
    buffer.full = keep == new_rows * n_envs
    buffer.pos = 0 if buffer.full else keep // n_envs


def read_state(checkpoint_dir: Path) -> dict:
    """The JSON state of the checkpoint in ``checkpoint_dir`` (a state from before priors were named is ``v1``'s)."""
    state = training.read_state(checkpoint_dir)
    state.setdefault("task_prior", "v1")
    return state


def build_model(config: TrainConfig, env):
    """A fresh DQN with the configured hyperparameters."""
    from stable_baselines3 import DQN

    hyper = config.hyper
    return DQN(
        "MlpPolicy",
        env,
        learning_rate=hyper.learning_rate,
        buffer_size=hyper.buffer_size,
        learning_starts=hyper.learning_starts,
        batch_size=hyper.batch_size,
        gamma=hyper.gamma,
        train_freq=hyper.train_freq,
        gradient_steps=hyper.gradient_steps,
        target_update_interval=hyper.target_update_interval,
        exploration_fraction=hyper.exploration_fraction,
        exploration_final_eps=hyper.exploration_final_eps,
        policy_kwargs={"net_arch": list(hyper.net_arch)},
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


def train(config: TrainConfig):
    """Train (or resume) up to ``config.total_steps`` steps, checkpointing every ``checkpoint_every``.

    A resume keeps the checkpoint's task prior and hyperparameters (it refuses others) and regroups its
    replay buffer for this session's number of envs (:func:`regroup_replay_buffer`).
    """
    import torch
    from stable_baselines3 import DQN

    torch.set_num_threads(1)
    task_prior(config.task_prior)  # an unknown name fails before any env starts
    if config.resume:
        state = read_state(config.checkpoint_dir)
        if state["task_prior"] != config.task_prior:
            raise ValueError(
                f"the checkpoint in {config.checkpoint_dir} was trained on task prior {state['task_prior']!r}, "
                f"not {config.task_prior!r}"
            )
        training.check_hyperparameters(state, config.hyper, config.checkpoint_dir)
        record = training.RunRecord.resumed(state)
        env = make_vec_env(config, seed_offset=state["steps"])
        model = training.load_checkpoint(DQN, config.checkpoint_dir, env)
        regroup_replay_buffer(model.replay_buffer, config.n_envs)
    else:
        record = training.RunRecord()
        env = make_vec_env(config, seed_offset=0)
        model = build_model(config, env)
    return training.continue_run(model, env, config.run_settings(config.n_envs, config.state_fields()), record)


def export_checkpoint(checkpoint_dir: Path, out_dir: Path, role: Role = "robot") -> Path:
    """Export the checkpoint's Q-network as the shipped artifact (weights and manifest) for ``role``."""
    from models.driving.artifact import export_network, network_from_checkpoint

    state = read_state(checkpoint_dir)
    described = {
        key: state[key] for key in ("steps", "total_steps", "seed", "n_envs", "hyperparameters", "wall_seconds")
    }
    described["segments"] = state.get("segments") or [{"from_steps": 0, "n_envs": state["n_envs"]}]
    described["last_episodes"] = state["history"][-1] if state["history"] else None
    network = network_from_checkpoint(checkpoint_dir / training.CHECKPOINT_MODEL)
    return export_network(network, out_dir, described, task_prior(state["task_prior"]), role)
