"""Train the goal-conditioned pushing actor-critic pi(s; omega), Q(s, a; omega) with stable-baselines3 SAC.

One SAC agent for every goal, as in the paper (appendix C: "a general policy parameterized by the block's
current position as well as the goal position", two hidden layers of 256): the goal is the env's
``desired_goal`` and is drawn from the prior at every reset, so a library of N goal hypotheses is one batched
pass of the actor and one of the critic (:mod:`models.pushing.library`). Hindsight relabelling (SB3's
``HerReplayBuffer``, "future" strategy, 4 relabelled goals per transition) turns the block's wanderings into
lessons about other goals; the other settings follow the published HER recipe for Fetch tasks
(learning rate 1e-3, tau 0.05, gamma 0.95) except the batch, halved to 128 for this machine's CPU budget.

Training runs in one ``learn`` call with a callback that checkpoints (model with optimizer state, replay
buffer, JSON state) every ``checkpoint_every`` steps, writing each file under a temporary name and renaming it,
so a kill leaves the previous checkpoint intact; ``resume`` continues from it (the trajectory cut by the
checkpoint is truncated in the buffer).
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from backend.envs.pushing import PlanarPushEnv, PushingConfig

CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_BUFFER = "replay_buffer.pkl"
CHECKPOINT_STATE = "state.json"


@dataclass(frozen=True)
class SACHyperparameters:
    """The SAC + HER settings (paper: SAC, 256 x 256; HER recipe for Fetch tasks where the paper is silent)."""

    learning_rate: float = 1e-3
    """Adam step size of actor, critics and entropy coefficient."""
    buffer_size: int = 150_000
    """Replay capacity [transitions] (the whole run: the task is cheap to remember)."""
    learning_starts: int = 1_000
    """Environment steps collected with random actions before the first gradient step."""
    batch_size: int = 128
    """Transitions per gradient step (half the recipe's 256: this machine's CPU budget)."""
    tau: float = 0.05
    """Polyak coefficient of the target critics."""
    gamma: float = PushingConfig().gamma
    """Discount per step."""
    train_freq: int = 1
    """Environment steps between gradient phases."""
    gradient_steps: int = 1
    """Gradient steps per phase."""
    n_sampled_goal: int = 4
    """Hindsight goals per real transition ("future" strategy)."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden widths of the actor and of each critic."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run of the pushing actor-critic."""

    total_steps: int = 150_000
    """Environment steps to reach; a resumed run continues up to this total."""
    seed: int = 0
    """Seed of the networks, the exploration and the episodes."""
    checkpoint_dir: Path = Path("models/checkpoints/pushing")
    """Where checkpoints go (and are read from with ``resume``)."""
    checkpoint_every: int = 5_000
    """Environment steps between checkpoints."""
    resume: bool = False
    """Continue from the checkpoint in ``checkpoint_dir``."""
    progress: bool = True
    """Show a progress bar."""
    hyper: SACHyperparameters = field(default_factory=SACHyperparameters)
    """The SAC settings."""


def make_vec_env(seed: int):
    """One training env (SAC with HER learns from a single env), seeded with ``seed``."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def build():
        env = Monitor(PlanarPushEnv(), info_keywords=("is_success",))
        env.reset(seed=seed)
        env.action_space.seed(seed)
        return env

    return DummyVecEnv([build])


def build_model(config: TrainConfig, env):
    """A fresh SAC with a hindsight replay buffer and the configured hyperparameters."""
    from stable_baselines3 import SAC, HerReplayBuffer

    hyper = config.hyper
    return SAC(
        "MultiInputPolicy",
        env,
        learning_rate=hyper.learning_rate,
        buffer_size=hyper.buffer_size,
        learning_starts=hyper.learning_starts,
        batch_size=hyper.batch_size,
        tau=hyper.tau,
        gamma=hyper.gamma,
        train_freq=hyper.train_freq,
        gradient_steps=hyper.gradient_steps,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": hyper.n_sampled_goal, "goal_selection_strategy": "future"},
        policy_kwargs={"net_arch": list(hyper.net_arch)},
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


def read_state(checkpoint_dir: Path) -> dict:
    """The JSON state of the checkpoint in ``checkpoint_dir``."""
    return json.loads((checkpoint_dir / CHECKPOINT_STATE).read_text())


@dataclass
class RunClock:
    """Wall time of a run across sessions: what earlier sessions spent plus this one's elapsed time."""

    before: float = 0.0
    started: float = field(default_factory=time.time)

    def total(self) -> float:
        return self.before + time.time() - self.started


def episode_summary(model) -> dict:
    """Mean return and training success rate of the recent episodes SB3 keeps."""
    infos = list(model.ep_info_buffer or [])
    successes = list(model.ep_success_buffer or [])
    summary: dict = {"episodes": len(infos)}
    if infos:
        summary["mean_return"] = float(np.mean([i["r"] for i in infos]))
    if successes:
        summary["success_rate"] = float(np.mean(successes))
    return summary


def progress_record(model, clock: RunClock) -> dict:
    """One line of the training history: steps, cumulative wall time and recent episode statistics."""
    return {"steps": int(model.num_timesteps), "wall_seconds": round(clock.total(), 1), **episode_summary(model)}


def save_checkpoint(model, config: TrainConfig, clock: RunClock, history: list[dict]) -> None:
    """Model (with optimizer), replay buffer and state, each written under a temporary name and renamed."""
    directory = config.checkpoint_dir
    directory.mkdir(parents=True, exist_ok=True)
    model.save(directory / ("tmp_" + CHECKPOINT_MODEL))
    model.save_replay_buffer(directory / ("tmp_" + CHECKPOINT_BUFFER))
    state = {
        "steps": int(model.num_timesteps),
        "total_steps": config.total_steps,
        "seed": config.seed,
        "hyperparameters": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config.hyper).items()},
        "env_config": asdict(PushingConfig()),
        "wall_seconds": round(clock.total(), 1),
        "history": history,
    }
    (directory / ("tmp_" + CHECKPOINT_STATE)).write_text(json.dumps(state, indent=2) + "\n")
    for name in (CHECKPOINT_MODEL, CHECKPOINT_BUFFER, CHECKPOINT_STATE):
        (directory / ("tmp_" + name)).replace(directory / name)


def make_checkpoint_callback(config: TrainConfig, clock: RunClock, history: list[dict]):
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
            mark = self.model.num_timesteps // config.checkpoint_every
            if mark > self.last_saved:
                self.last_saved = mark
                history.append(progress_record(self.model, clock))
                save_checkpoint(self.model, config, clock, history)

    return Checkpoint()


def train(config: TrainConfig):
    """Train (or resume) up to ``config.total_steps`` steps, checkpointing every ``checkpoint_every``."""
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    clock = RunClock()
    history: list[dict] = []
    if config.resume:
        state = read_state(config.checkpoint_dir)
        history = state["history"]
        clock.before = state["wall_seconds"]
        env = make_vec_env(config.seed + state["steps"])
        model = SAC.load(config.checkpoint_dir / CHECKPOINT_MODEL, env=env, device="cpu")
        with warnings.catch_warnings():
            # The resumed env starts a fresh episode, so cutting the checkpoint's open trajectory is intended.
            warnings.filterwarnings("ignore", message="The last trajectory in the replay buffer will be truncated")
            model.load_replay_buffer(config.checkpoint_dir / CHECKPOINT_BUFFER, truncate_last_traj=True)
    else:
        env = make_vec_env(config.seed)
        model = build_model(config, env)
    try:
        remaining = config.total_steps - model.num_timesteps
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                reset_num_timesteps=False,
                progress_bar=config.progress,
                callback=make_checkpoint_callback(config, clock, history),
            )
            if not history or history[-1]["steps"] != model.num_timesteps:
                history.append(progress_record(model, clock))
            save_checkpoint(model, config, clock, history)
    finally:
        env.close()
    return model
