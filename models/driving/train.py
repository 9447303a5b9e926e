"""Train the task-conditioned driving DQN Q(s, a; omega) with stable-baselines3.

One network for every task instead of the paper's one DQN per task (587 of them): the input is the env's
task-conditioned observation (Kinematics 5 x 5, the task encoding, the last longitudinal command) and omega
is drawn from the task prior (``TrainConfig.task_prior``, one of :data:`backend.envs.tasks.PRIORS`) at every
reset, so a library of N hypotheses is one batched forward pass
(:mod:`models.mlp`). Hyperparameters are the paper's (batch 32, replay 15,000, Adam 5e-4, gamma 0.8, MLP
256 x 256) and, where the paper is silent, highway-env's published DQN recipe that they come from
(learning starts at 200 steps, one gradient step per environment step, target network synced every 50
updates, epsilon decaying over the first 70% of training).

Training runs in chunks between checkpoints; a checkpoint (model with optimizer state, replay buffer and a
JSON state) lets a later session continue with ``--resume``. A run from scratch is deterministic for its
seed; after a resume the environment seeds are derived from the seed and the step count, so a resumed run is
deterministic for (seed, checkpoint) but its random draws differ from an uninterrupted run's.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from backend.envs.highway import InterjectHighwayEnv
from backend.envs.tasks import DEFAULT_PRIOR, task_prior
from models.driving.artifact import Role

if TYPE_CHECKING:
    import gymnasium

CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_BUFFER = "replay_buffer.pkl"
CHECKPOINT_STATE = "state.json"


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


@dataclass(frozen=True)
class TrainConfig:
    """One training run of the driving Q-library."""

    total_steps: int = 200_000
    """Environment steps (over all envs) to reach; a resumed run continues up to this total."""
    n_envs: int = 2
    """Parallel environments (subprocesses when more than one)."""
    seed: int = 0
    """Seed of the network initialisation, exploration and traffic."""
    checkpoint_dir: Path = Path("models/checkpoints/driving")
    """Where checkpoints go (and are read from with ``resume``)."""
    checkpoint_every: int = 10_000
    """Environment steps between checkpoints."""
    task_prior: str = DEFAULT_PRIOR.name
    """Name of the task prior omega is drawn from (and encoded with); a resume keeps the checkpoint's."""
    resume: bool = False
    """Continue from the checkpoint in ``checkpoint_dir``."""
    progress: bool = True
    """Show a progress bar."""
    hyper: DQNHyperparameters = field(default_factory=DQNHyperparameters)
    """The DQN settings."""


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
    state = json.loads((checkpoint_dir / CHECKPOINT_STATE).read_text())
    state.setdefault("task_prior", "v1")
    return state


@dataclass
class RunClock:
    """Wall time of a run across sessions: what earlier sessions spent plus this one's elapsed time."""

    before: float = 0.0
    started: float = field(default_factory=time.time)

    def total(self) -> float:
        return self.before + time.time() - self.started


def progress_record(model, clock: RunClock) -> dict:
    """One line of the training history: steps, cumulative wall time and recent episode statistics."""
    return {"steps": int(model.num_timesteps), "wall_seconds": round(clock.total(), 1), **episode_summary(model)}


def hyperparameter_record(hyper: DQNHyperparameters) -> dict:
    """The hyperparameters as the checkpoint's JSON state stores them (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(hyper).items()}


def save_checkpoint(model, config: TrainConfig, clock: RunClock, history: list[dict], segments: list[dict]) -> None:
    """Model (with optimizer), replay buffer and state. Every file is written under a temporary name and
    renamed into place, so a kill mid-write leaves the previous checkpoint's files intact."""
    directory = config.checkpoint_dir
    directory.mkdir(parents=True, exist_ok=True)
    model.save(directory / ("tmp_" + CHECKPOINT_MODEL))
    model.save_replay_buffer(directory / ("tmp_" + CHECKPOINT_BUFFER))
    state = {
        "steps": int(model.num_timesteps),
        "total_steps": config.total_steps,
        "seed": config.seed,
        "n_envs": config.n_envs,
        "task_prior": config.task_prior,
        "hyperparameters": hyperparameter_record(config.hyper),
        "wall_seconds": round(clock.total(), 1),
        "history": history,
        "segments": segments,
    }
    (directory / ("tmp_" + CHECKPOINT_STATE)).write_text(json.dumps(state, indent=2) + "\n")
    for name in (CHECKPOINT_MODEL, CHECKPOINT_BUFFER, CHECKPOINT_STATE):
        (directory / ("tmp_" + name)).replace(directory / name)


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


def episode_summary(model) -> dict:
    """Mean return and length of the recent episodes SB3 keeps (its episode info buffer)."""
    infos = list(model.ep_info_buffer or [])
    if not infos:
        return {"episodes": 0}
    return {
        "episodes": len(infos),
        "mean_return": float(np.mean([i["r"] for i in infos])),
        "mean_length": float(np.mean([i["l"] for i in infos])),
    }


def make_checkpoint_callback(config: TrainConfig, clock: RunClock, history: list[dict], segments: list[dict]):
    """An SB3 callback that checkpoints every ``config.checkpoint_every`` environment steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_saved = -1

        def _on_training_start(self) -> None:
            self.last_saved = self.model.num_timesteps // config.checkpoint_every

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # After the rollout's transitions are in the replay buffer (on_step comes before they are stored).
            mark = self.model.num_timesteps // config.checkpoint_every
            if mark > self.last_saved:
                self.last_saved = mark
                history.append(progress_record(self.model, clock))
                save_checkpoint(self.model, config, clock, history, segments)

    return Checkpoint()


def train(config: TrainConfig):
    """Train (or resume) up to ``config.total_steps`` steps, checkpointing every ``checkpoint_every``.

    One ``learn`` call spans the rest of the run, so SB3's epsilon schedule is measured against the whole
    run, also after a resume (``reset_num_timesteps=False`` keeps the step count).
    """
    import torch
    from stable_baselines3 import DQN

    torch.set_num_threads(1)
    task_prior(config.task_prior)  # an unknown name fails before any env starts
    clock = RunClock()
    history: list[dict] = []
    if config.resume:
        state = read_state(config.checkpoint_dir)
        if state["task_prior"] != config.task_prior:
            raise ValueError(
                f"the checkpoint in {config.checkpoint_dir} was trained on task prior {state['task_prior']!r}, "
                f"not {config.task_prior!r}"
            )
        if state["hyperparameters"] != hyperparameter_record(config.hyper):
            raise ValueError(f"the checkpoint in {config.checkpoint_dir} was trained with other hyperparameters")
        history = state["history"]
        clock.before = state["wall_seconds"]
        env = make_vec_env(config, seed_offset=state["steps"])
        model = DQN.load(config.checkpoint_dir / CHECKPOINT_MODEL, env=env, device="cpu")
        model.load_replay_buffer(config.checkpoint_dir / CHECKPOINT_BUFFER)
        regroup_replay_buffer(model.replay_buffer, config.n_envs)
        segments = state.get("segments") or [
            {"from_steps": 0, "n_envs": state["n_envs"], "total_steps": state["total_steps"]}
        ]
    else:
        env = make_vec_env(config, seed_offset=0)
        model = build_model(config, env)
        segments = []
    segment = {"from_steps": int(model.num_timesteps), "n_envs": config.n_envs, "total_steps": config.total_steps}
    if not segments or any(segments[-1].get(key) != segment[key] for key in ("n_envs", "total_steps")):
        segments.append(segment)  # where the envs or the run's total (and so the epsilon schedule) changed
    try:
        remaining = config.total_steps - model.num_timesteps
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                reset_num_timesteps=False,
                progress_bar=config.progress,
                callback=make_checkpoint_callback(config, clock, history, segments),
            )
            if not history or history[-1]["steps"] != model.num_timesteps:
                history.append(progress_record(model, clock))
            save_checkpoint(model, config, clock, history, segments)
    finally:
        env.close()
    return model


def export_checkpoint(checkpoint_dir: Path, out_dir: Path, role: Role = "robot") -> Path:
    """Export the checkpoint's Q-network as the shipped artifact (weights and manifest) for ``role``."""
    from models.driving.artifact import export_network, network_from_checkpoint

    state = read_state(checkpoint_dir)
    training = {
        key: state[key] for key in ("steps", "total_steps", "seed", "n_envs", "hyperparameters", "wall_seconds")
    }
    training["segments"] = state.get("segments") or [{"from_steps": 0, "n_envs": state["n_envs"]}]
    training["last_episodes"] = state["history"][-1] if state["history"] else None
    network = network_from_checkpoint(checkpoint_dir / CHECKPOINT_MODEL)
    return export_network(network, out_dir, training, task_prior(state["task_prior"]), role)
