"""The paper's GridWorld Pareto sweeps (appendix A) with simulated experts.

Each (method, parameter) point runs the same episodes: episode k draws its goal, the expert's answers and
the strategy's coin flips from streams spawned from ``SeedSequence([seed, k])``, so every point sees the same
goals (common random numbers) and every number in the CSV can be reproduced from the seed.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from analysis.compare import KNOWN_TASK, episodes_path, reference_jobs, write_episodes
from analysis.pareto import EpisodeRow, SweepPoint, plot_frontiers
from analysis.sweeps.streams import episode_streams
from backend.agent import OnlineAgent
from backend.compute import Compute, run_jobs
from backend.envs.gridworld import HORIZON, GridWorld, TabularQLibrary, value_iteration
from backend.querying import ArgmaxHuman, BoltzmannHuman, RepeatRule, SimulatedExpert, make_discrete_strategy

CSV_COLUMNS = ("method", "param", "mean_queries", "mean_score", "se_score", "episodes")
METHODS = ("evoi", "uncertainty", "random")


def log_grid(low: float, high: float, ratio: float = 1.05) -> np.ndarray:
    """Parameters from ``low`` to ``high`` with a constant ratio (the paper's step of log(1.05))."""
    count = int(np.floor(np.log(high / low) / np.log(ratio) + 1e-9)) + 1
    return low * ratio ** np.arange(count)


#: The paper's parameter grids (appendix A).
PAPER_GRIDS: dict[str, tuple[float, float]] = {
    "evoi": (1e-4, 1e-1),
    "uncertainty": (1e-4, 1e1),
    "random": (0.05, 0.5),
}


@dataclass(frozen=True)
class GridSweepConfig:
    """One GridWorld sweep.

    :param map_name: ``empty``, ``maze`` or ``rooms``.
    :param episodes: episodes per (method, parameter) point.
    :param seed: root seed of all randomness.
    :param expert: ``boltzmann`` (answers with precision ``beta`` on the true goal's Q) or ``argmax``.
    :param beta: precision of the robot's human model (and of the Boltzmann expert).
    :param repeat_rule: handling of a repeated pair at the same state.
    """

    map_name: str
    episodes: int = 200
    seed: int = 0
    expert: str = "boltzmann"
    beta: float = 10.0
    repeat_rule: RepeatRule = RepeatRule.EXCLUDE

    def make_expert(self) -> SimulatedExpert:
        if self.expert == "boltzmann":
            return BoltzmannHuman(self.beta)
        if self.expert == "argmax":
            return ArgmaxHuman()
        raise ValueError(f"expert must be 'boltzmann' or 'argmax', got {self.expert!r}")


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one simulated episode."""

    score: float
    queries: int
    steps: int


@cache
def gridworld_library(map_name: str) -> tuple[GridWorld, TabularQLibrary]:
    """The world and its Q-library over all goals (value iteration, cached per process)."""
    world = GridWorld.named(map_name)
    return world, TabularQLibrary(value_iteration(world))


def run_episode(config: GridSweepConfig, agent: OnlineAgent | None, episode: int) -> EpisodeResult:
    """One episode: the expert knows the goal, the agent acts and asks until it terminates or 50 steps pass.

    ``agent`` None is the robot that knows the goal: its library holds the true goal alone, it never asks.
    """
    world, library = gridworld_library(config.map_name)
    goal_rng, expert_rng, strategy_rng = episode_streams(config.seed, episode)
    goal_index = int(goal_rng.integers(library.n_hypotheses))
    goal = world.goals[goal_index]
    if agent is None:
        known = TabularQLibrary(library.q[goal_index : goal_index + 1])
        agent = OnlineAgent(known, make_discrete_strategy("random", 0.0), config.beta)
    expert = config.make_expert()
    agent.reset()
    state, score = world.start_state, 0.0
    for step in range(HORIZON):
        agent.observe(state)
        q_true = library.q[goal_index, state]
        decision = agent.decide(strategy_rng)
        while decision.is_query:
            first, second = decision.query_pair
            chosen = 0 if expert.prefers_first(q_true[first], q_true[second], expert_rng) else 1
            agent.learn(decision, chosen)
            decision = agent.decide(strategy_rng)
        state, reward, terminated = world.step(state, decision.action, goal)
        score += reward
        if terminated:
            return EpisodeResult(score, agent.n_queries, step + 1)
    return EpisodeResult(score, agent.n_queries, HORIZON)


def run_point(config: GridSweepConfig, method: str, param: float) -> SweepPoint:
    """Run every episode of one (method, parameter) point."""
    _, library = gridworld_library(config.map_name)
    agent = None
    if method != KNOWN_TASK[0]:
        strategy = make_discrete_strategy(method, param)
        agent = OnlineAgent(library, strategy, config.beta, repeat_rule=config.repeat_rule)
    results = [run_episode(config, agent, k) for k in range(config.episodes)]
    scores = np.array([r.score for r in results])
    queries = np.array([r.queries for r in results])
    se = float(scores.std(ddof=1) / np.sqrt(len(scores))) if len(scores) > 1 else 0.0
    rows = tuple(EpisodeRow(k, r.queries, r.score) for k, r in enumerate(results))
    return SweepPoint(method, float(param), float(queries.mean()), float(scores.mean()), se, len(results), rows)


def _run_job(job: tuple[GridSweepConfig, str, float]) -> SweepPoint:
    return run_point(*job)


def sweep_jobs(config: GridSweepConfig, every: int = 1) -> list[tuple[GridSweepConfig, str, float]]:
    """Every (config, method, parameter) of the paper's grids, or every ``every``-th parameter of each."""
    return [(config, method, float(p)) for method in METHODS for p in log_grid(*PAPER_GRIDS[method])[::every]]


def run_points(jobs: list[tuple[GridSweepConfig, str, float]], compute: Compute | None = None) -> list[SweepPoint]:
    """Run points on ``compute``'s engine (default: local processes, one per core), in job order."""
    return run_jobs(_run_job, jobs, compute, desc="gridworld sweep")


def write_csv(points: list[SweepPoint], out: Path) -> None:
    """One row per (method, parameter), columns :data:`CSV_COLUMNS`."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for p in points:
            writer.writerow(
                [
                    p.method,
                    f"{p.param:.6g}",
                    f"{p.mean_queries:.4f}",
                    f"{p.mean_score:.4f}",
                    f"{p.se_score:.4f}",
                    p.episodes,
                ]
            )


def run_gridworld_sweep(
    config: GridSweepConfig, out: Path, plot: Path | None = None, compute: Compute | None = None, every: int = 1
) -> list[SweepPoint]:
    """The full sweep of one variant: CSV, the per-episode table beside it (with the references of
    :mod:`analysis.compare`), and the Pareto plot if ``plot`` is given."""
    jobs = sweep_jobs(config, every)
    references = reference_jobs(config, [(method, param) for _, method, param in jobs])
    everything = run_points(jobs + references, compute)
    points = everything[: len(jobs)]
    write_csv(points, out)
    write_episodes(everything, episodes_path(out))
    if plot is not None:
        title = f"GridWorld {config.map_name}: {config.expert} expert, beta={config.beta:g}"
        plot_frontiers(points, plot, title=title)
    return points


#: One setting per method for the quick demo of ``make run``.
DEMO_SETTINGS = (("evoi", 0.001), ("uncertainty", 0.001), ("random", 0.2))


def run_gridworld_demo(
    episodes: int = 100, seed: int = 0, expert: str = "argmax", beta: float = 50.0
) -> list[SweepPoint]:
    """Each method at one setting on every variant; prints the table (settings of the committed sweeps)."""
    jobs = [
        (GridSweepConfig(map_name=name, episodes=episodes, seed=seed, expert=expert, beta=beta), method, param)
        for name in ("empty", "maze", "rooms")
        for method, param in DEMO_SETTINGS
    ]
    points = run_points(jobs)
    table = Table(title=f"GridWorld demo: {episodes} episodes per cell, {expert} expert, robot beta={beta:g}")
    for column in ("map", "method", "param", "queries / episode", "score (± SE)"):
        table.add_column(column)
    for (config, _, _), p in zip(jobs, points, strict=True):
        table.add_row(
            config.map_name, p.method, f"{p.param:g}", f"{p.mean_queries:.2f}", f"{p.mean_score:.3f} ± {p.se_score:.3f}"
        )
    Console().print(table)
    return points
