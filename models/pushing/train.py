"""Train the goal-conditioned pushing actor-critic pi(s; omega), Q(s, a; omega) with stable-baselines3 SAC.

One SAC agent for every goal, as in the paper (appendix C: "a general policy parameterized by the block's
current position as well as the goal position", two hidden layers of 256): the goal is the env's
``desired_goal`` and is drawn from the prior at every reset, so a library of N goal hypotheses is one batched
pass of the actor and one of the critic (:mod:`models.pushing.library`). Hindsight relabelling (SB3's
``HerReplayBuffer``, "future" strategy, 4 relabelled goals per transition) turns the block's wanderings into
lessons about other goals; the other settings follow the published HER recipe for Fetch tasks
(learning rate 1e-3, tau 0.05, gamma 0.95) except the batch, halved to 128 for this machine's CPU budget.

Checkpoints and resume are the shared harness's (:mod:`models.training`: one ``learn`` call, a checkpoint every
``checkpoint_every`` steps, written so that a kill leaves the previous one intact); ``resume`` continues from
the last one (the trajectory cut by the checkpoint is truncated in the buffer).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

from backend.envs.pushing import PlanarPushEnv, PushingConfig
from models import training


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


@dataclass(frozen=True, kw_only=True)
class TrainConfig(training.RunConfig):
    """One training run of the pushing actor-critic (the harness's options with this run's defaults, and its own)."""

    total_steps: int = 150_000
    checkpoint_dir: Path = Path("models/checkpoints/pushing")
    checkpoint_every: int = 5_000
    hyper: SACHyperparameters = field(default_factory=SACHyperparameters)
    """The SAC settings."""

    def state_fields(self) -> dict[str, object]:
        """What the checkpoint's state records of this run besides the harness's entries."""
        return {
            "seed": self.seed,
            "hyperparameters": training.hyperparameter_record(self.hyper),
            "env_config": asdict(PushingConfig()),
        }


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


def train(config: TrainConfig):
    """Train (or resume) up to ``config.total_steps`` steps, checkpointing every ``checkpoint_every``.

    A resume refuses other hyperparameters than the checkpoint's, and cuts the trajectory the checkpoint
    interrupted (the resumed env starts a fresh episode).
    """
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    if config.resume:
        state = training.read_state(config.checkpoint_dir)
        training.check_hyperparameters(state, config.hyper, config.checkpoint_dir)
        record = training.RunRecord.resumed(state)
        env = make_vec_env(config.seed + state["steps"])
        with warnings.catch_warnings():
            # The resumed env starts a fresh episode, so cutting the checkpoint's open trajectory is intended.
            warnings.filterwarnings("ignore", message="The last trajectory in the replay buffer will be truncated")
            model = training.load_checkpoint(SAC, config.checkpoint_dir, env, truncate_last_traj=True)
    else:
        record = training.RunRecord()
        env = make_vec_env(config.seed)
        model = build_model(config, env)
    return training.continue_run(model, env, config.run_settings(1, config.state_fields()), record)
