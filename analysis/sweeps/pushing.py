"""The paper's block-pushing simulation experiment (Sec. IV-C, appendix C): continuous EVOI with M sampled
candidate pairs, Random (two random actions with probability p) and Uncertainty, over parameter grids, with a
simulated expert, on the goal-conditioned actor-critic.

The robot's hypotheses are ``n_hypotheses`` goals from the prior (``library_seed``). Episode k draws its true
goal (not in the library), its start and the expert's and the strategy's randomness from streams spawned from
``SeedSequence([seed, k])``: every (method, parameter) point sees the same episodes (common random numbers).
The expert answers with a Boltzmann model (beta 10) of the critic conditioned on the true goal.

The score of an episode is the fraction of the block's initial distance to the true goal that the robot
closed by the end, ``max(0, 1 - d_end / d_start)``: 1 at the goal, 0 if the block ended no closer. (Unclipped,
a block that started 3 cm from the goal and was pushed 15 cm away would score -4 and one such episode would
outweigh dozens of good ones.) The CSV also has the success rate (the block within the success radius at the
end).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from analysis.compare import KNOWN_TASK, NEVER_ASK, episodes_path, reference_jobs, write_episodes
from analysis.pareto import EpisodeRow, SweepPoint, plot_frontiers
from analysis.sweeps.streams import episode_streams
from backend.agent import ContinuousAgent
from backend.compute import Compute, run_jobs, use_one_thread
from backend.envs.pushing import PlanarPushEnv, goal_reached, sample_goals
from backend.querying import (
    BoltzmannHuman,
    ContinuousEVOIStrategy,
    ContinuousRandomStrategy,
    ContinuousStrategy,
    ContinuousUncertaintyStrategy,
)
from models.pushing.artifact import PRETRAINED_DIR, load_network
from models.pushing.library import GoalLibrary
from models.pushing.network import GoalConditionedActorCritic

#: The paper's block-pushing grids (appendix C).
PAPER_PUSHING_GRIDS: dict[str, tuple[float, ...]] = {
    "evoi": (0.0075, 0.015, 0.03, 0.06, 0.12),
    "uncertainty": (0.0025, 0.005, 0.01, 0.02, 0.04),
    "random": (0.111, 0.167, 0.25, 0.375, 0.563),
}
PUSHING_CSV_COLUMNS = ("method", "param", "mean_queries", "mean_score", "se_score", "episodes", "success_rate")


def make_continuous_strategy(method: str, parameter: float, n_pairs: int) -> ContinuousStrategy:
    """The continuous strategy of ``method`` (evoi, uncertainty, random); Random always samples one pair."""
    if method == "evoi":
        return ContinuousEVOIStrategy(c=parameter, n_pairs=n_pairs)
    if method == "uncertainty":
        return ContinuousUncertaintyStrategy(threshold=parameter, n_pairs=n_pairs)
    if method == "random":
        return ContinuousRandomStrategy(p=parameter)
    raise ValueError(f"method must be evoi, uncertainty or random, got {method!r}")


@dataclass(frozen=True)
class PushingSweepConfig:
    """One pushing sweep.

    :param episodes: evaluation episodes per (method, parameter) point.
    :param n_hypotheses: goals in the robot's library.
    :param n_pairs: M, candidate pairs sampled per decision by EVOI and Uncertainty (the original used 200).
    :param library_seed: seed of the library's goals.
    :param seed: seed of the episodes, the expert and the strategies.
    :param beta: precision of the robot's human model and of the simulated expert.
    :param max_queries_per_step: the agent's cap on queries at one state.
    :param model_dir: the shipped actor-critic's folder.
    """

    episodes: int = 100
    n_hypotheses: int = 32
    n_pairs: int = 32
    library_seed: int = 1
    seed: int = 0
    beta: float = 10.0
    max_queries_per_step: int = 10
    model_dir: Path = field(default=PRETRAINED_DIR)


@dataclass(frozen=True)
class PushingEpisode:
    """Outcome of one simulated pushing episode."""

    score: float
    queries: int
    success: bool


@cache
def _network(model_dir: Path) -> GoalConditionedActorCritic:
    return load_network(model_dir)


def library_goals(config: PushingSweepConfig) -> np.ndarray:
    """The robot's hypotheses: ``n_hypotheses`` goals from the prior, seeded by ``library_seed``."""
    return sample_goals(np.random.default_rng(config.library_seed), config.n_hypotheses)


def run_pushing_episode(
    config: PushingSweepConfig,
    network: GoalConditionedActorCritic,
    agent: ContinuousAgent[dict[str, np.ndarray]] | None,
    episode: int,
) -> PushingEpisode:
    """One episode: the expert knows the true goal; the agent asks and acts for the env's horizon.

    ``agent`` None is the robot that knows the goal: the actor-critic bound to the true goal alone, never
    asking (the known-task reference of :mod:`analysis.compare`).
    """
    task_rng, expert_rng, strategy_rng = episode_streams(config.seed, episode)
    true_goal = sample_goals(task_rng, 1)[0]
    if agent is None:
        strategy = make_continuous_strategy(*NEVER_ASK, config.n_pairs)
        agent = ContinuousAgent(GoalLibrary(network, true_goal[None, :]), strategy, config.beta, n_hypotheses=1)
    env = PlanarPushEnv()
    obs, _ = env.reset(seed=int(task_rng.integers(2**31)), options={"goal": true_goal})
    start_distance = float(np.linalg.norm(env.block - env.goal))
    expert_library = GoalLibrary(network, true_goal[None, :])
    expert = BoltzmannHuman(config.beta)
    agent.reset()
    for _ in range(env.config.horizon):
        agent.observe(obs)
        decision = agent.decide(strategy_rng)
        while decision.is_query:
            q_true = expert_library.q(obs, np.stack(decision.query_pair))[0]
            chosen = 0 if expert.prefers_first(q_true[0], q_true[1], expert_rng) else 1
            agent.learn(decision, chosen)
            decision = agent.decide(strategy_rng)
        obs, _, _, _, _ = env.step(decision.action)
    final_distance = float(np.linalg.norm(env.block - env.goal))
    success = bool(goal_reached(env.block, env.goal, env.config.success_radius))
    return PushingEpisode(max(0.0, 1.0 - final_distance / start_distance), agent.n_queries, success)


@dataclass(frozen=True)
class PushingPoint:
    """A sweep point with the success rate the pushing CSV adds."""

    point: SweepPoint
    success_rate: float


def run_pushing_point(config: PushingSweepConfig, method: str, param: float) -> PushingPoint:
    """Every evaluation episode of one (method, parameter) point."""
    use_one_thread()
    network = _network(config.model_dir)
    goals = library_goals(config)
    agent = None
    if method != KNOWN_TASK[0]:
        agent = ContinuousAgent(
            GoalLibrary(network, goals),
            make_continuous_strategy(method, param, config.n_pairs),
            config.beta,
            n_hypotheses=goals.shape[0],
            max_queries_per_step=config.max_queries_per_step,
        )
    results = [run_pushing_episode(config, network, agent, k) for k in range(config.episodes)]
    scores = np.array([r.score for r in results])
    se = float(scores.std(ddof=1) / np.sqrt(len(scores))) if len(scores) > 1 else 0.0
    queries = float(np.mean([r.queries for r in results]))
    rows = tuple(EpisodeRow(k, r.queries, r.score) for k, r in enumerate(results))
    point = SweepPoint(method, float(param), queries, float(scores.mean()), se, len(results), rows)
    return PushingPoint(point, float(np.mean([r.success for r in results])))


def _run_star(job: tuple[PushingSweepConfig, str, float]) -> PushingPoint:
    return run_pushing_point(*job)


def run_pushing_points(
    jobs: list[tuple[PushingSweepConfig, str, float]], compute: Compute | None = None
) -> list[PushingPoint]:
    """Run points on ``compute``'s engine (default: local processes, one per core), in job order."""
    return run_jobs(_run_star, jobs, compute, desc="pushing sweep")


def write_pushing_csv(points: list[PushingPoint], out: Path) -> None:
    """One row per (method, parameter), columns :data:`PUSHING_CSV_COLUMNS`."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(PUSHING_CSV_COLUMNS)
        for item in points:
            p = item.point
            writer.writerow(
                [
                    p.method,
                    f"{p.param:.6g}",
                    f"{p.mean_queries:.4f}",
                    f"{p.mean_score:.4f}",
                    f"{p.se_score:.4f}",
                    p.episodes,
                    f"{item.success_rate:.4f}",
                ]
            )


def run_pushing_sweep(
    config: PushingSweepConfig,
    grids: dict[str, tuple[float, ...]],
    out: Path,
    plot: Path | None = None,
    compute: Compute | None = None,
) -> list[PushingPoint]:
    """The sweep over ``grids`` (method -> parameters): CSV, and the Pareto plot if ``plot`` is given."""
    jobs = [(config, method, float(p)) for method, params in grids.items() for p in params]
    references = reference_jobs(config, [(method, param) for _, method, param in jobs])
    everything = run_pushing_points(jobs + references, compute)
    points = everything[: len(jobs)]
    write_pushing_csv(points, out)
    write_episodes([p.point for p in everything], episodes_path(out))
    if plot is not None:
        title = f"Block pushing: Boltzmann expert, beta={config.beta:g}, M={config.n_pairs}"
        plot_frontiers([p.point for p in points], plot, title=title)
    return points
