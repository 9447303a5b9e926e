"""Training throughput of SB3 DQN on the driving world: the vectorised road against the scalar fast road and stock.

Three DQN runs of ``models.driving.train`` (the paper's hyperparameters and the task-conditioned training env,
one env in this process, so that its CPU time is the env's and the learner's together), one per road: the
vectorised road (``fast=True``), the scalar fast road (:class:`~backend.bench.road.ScalarFastRoadEnv`, what
``fast=True`` was before it) and stock highway-env (``fast=False``). They learn in rotation, ``chunk`` steps
each in turn, so that a neighbour's load on a shared machine falls on all three alike; each is timed in
process CPU seconds. Learning starts after ``LEARNING_STARTS`` steps instead of the recipe's 200, so that
nearly every measured step also takes its gradient step, as in the bulk of a real run.
"""

from __future__ import annotations

import dataclasses
import os
import time

from backend.bench.report import BenchCase, BenchResult
from backend.bench.road import ScalarFastRoadEnv
from backend.envs.highway import InterjectHighwayEnv
from backend.envs.tasks import DEFAULT_PRIOR

#: environment steps per road (the stock road costs 0.2-0.4 s of CPU each; a short run that fits a shared machine)
STEPS = 150
#: steps each run learns before the next one takes its turn
CHUNK = 30
#: a batch's worth of transitions before the first gradient step
LEARNING_STARTS = 32
SEED = 0

ROADS: dict[str, tuple[type[InterjectHighwayEnv], bool]] = {
    "vector": (InterjectHighwayEnv, True),
    "scalar": (ScalarFastRoadEnv, True),
    "stock": (InterjectHighwayEnv, False),
}


def _model(env_class: type[InterjectHighwayEnv], fast: bool):
    """A fresh DQN of the paper's recipe on one task-conditioned training env of the given road."""
    from gymnasium.wrappers import RecordEpisodeStatistics
    from stable_baselines3.common.vec_env import DummyVecEnv

    from models.driving.train import DQNHyperparameters, TrainConfig, build_model

    def build():
        env = RecordEpisodeStatistics(env_class(config={"task_prior": DEFAULT_PRIOR.name}, fast=fast, conditioned=True))
        env.reset(seed=SEED)
        env.action_space.seed(SEED)
        return env

    hyper = dataclasses.replace(DQNHyperparameters(), learning_starts=LEARNING_STARTS)
    return build_model(TrainConfig(n_envs=1, seed=SEED, hyper=hyper), DummyVecEnv([build]))


def run(steps: int = STEPS, chunk: int = CHUNK) -> BenchResult:
    """Environment steps per CPU second of DQN training on each road (``steps`` each, in turns of ``chunk``)."""
    import torch

    torch.set_num_threads(1)  # as models.driving.train does
    load = os.getloadavg()[0]
    models = {name: _model(*spec) for name, spec in ROADS.items()}
    seconds = dict.fromkeys(models, 0.0)
    done = 0
    while done < steps:
        size = min(chunk, steps - done)
        for name, model in models.items():
            start = time.process_time()
            model.learn(total_timesteps=size, reset_num_timesteps=False)
            seconds[name] += time.process_time() - start
        done += size
    rate = {name: steps / seconds[name] for name in models}
    unit = "env steps per CPU second"
    cases = [
        BenchCase("DQN training: vector road vs scalar fast road", rate["vector"], rate["scalar"], unit, True),
        BenchCase("DQN training: vector road vs stock", rate["vector"], rate["stock"], unit, True),
    ]
    description = (
        f"SB3 DQN of models.driving.train (paper hyperparameters, learning from step {LEARNING_STARTS}), one env"
        f" per road in this process, {steps} steps each in turns of {chunk}; the scalar FastRoad and stock"
        f" highway-env (fast=False); load average {load:.1f} at the start"
    )
    return BenchResult("training", description, cases)
