"""The paper's driving simulation experiment (Sec. IV-A, Fig. 3): EVOI, Random and Uncertainty with a
simulated expert, over parameter grids, on the task-conditioned Q-library.

The robot's hypotheses are 100 tasks from the prior (``library_seed``); each evaluation episode draws its true
task separately (not in the library) and its traffic from ``SeedSequence([seed, episode])``, identical across
methods and parameters (common random numbers). The score of an episode is its return under the true task (the
env's reward, in [0, 1] per step, summed over the 40 steps).

Who answers is a :class:`analysis.teacher.Teacher`. The paper's simulated expert (``robot_q``) is Boltzmann
(beta 10) on the robot's own network at a true task drawn from the prior: the robot's model of the person is
then exactly right. ``tasks="persona"`` with an ``outcome`` teacher simulates the study's participants, as
``interject bots`` does against a server (:mod:`analysis.bots`): the true task is a drawn persona's
stated-preference task, and each answer a choice over where the two options' one-second previews leave the car.
A ``people_q`` teacher answers by the people model, a network trained apart from the robot's. Calibrating a
study protocol with the study's teacher matches the query counts a simulated study will see.

``block_size > 1`` drives the episodes in blocks, as a study's participant drives a condition's block: one
true task per block, and the robot's belief carried from drive to drive (the server starts each drive of a
block from the posterior after the block's earlier ones). ``scenario_seeds`` then gives the traffic of each
drive of a block, as a protocol's ``seeds`` do. With the defaults (blocks of one, drawn traffic) every
episode is what it always was.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

import numpy as np

from analysis.bots.choice import Outcome
from analysis.bots.persona import Persona, draw_persona
from analysis.compare import KNOWN_TASK, episodes_path, reference_jobs, write_episodes
from analysis.metrics import repetitive_steps
from analysis.pareto import EpisodeRow, SweepPoint, plot_frontiers
from analysis.sweeps.streams import episode_streams
from analysis.teacher import Teacher
from backend.agent import OnlineAgent
from backend.compute import Compute, run_jobs
from backend.envs.highway import InterjectHighwayEnv
from backend.envs.safety import safety_filter
from backend.envs.scenarios import ScenarioOrder, ordered_seeds, shuffle_generator
from backend.envs.tasks import DrivingTask, TaskPrior, encode_tasks, sample_task, sample_tasks
from backend.querying import RepeatRule, make_discrete_strategy
from models.driving.artifact import PEOPLE_DIR, PRETRAINED_DIR, Role, load_network, load_task_prior
from models.mlp import BoundLibrary, TaskConditionedMLP

#: The paper's driving grids (appendix B); Uncertainty's depend on the Q scale and are re-calibrated.
PAPER_DRIVING_GRIDS: dict[str, tuple[float, ...]] = {
    "evoi": (0.002, 0.01, 0.05, 0.25, 1.25),
    "uncertainty": (30.67, 46.0, 69.0, 103.5, 155.25),
    "random": (0.025, 0.05, 0.1, 0.2, 0.4),
}
DRIVING_CSV_COLUMNS = (
    "method",
    "param",
    "mean_queries",
    "mean_score",
    "se_score",
    "episodes",
    "crash_rate",
    "mean_repetitive",
    "paired_gain",
    "se_paired_gain",
)
#: the never-query agent (acting on the prior mean), the reference of the paired gains
NEVER_QUERY = ("random", 0.0)
PAPER_EXPERT = Teacher(answer_model="robot_q")
"""The paper's simulated expert: Boltzmann (beta 10) on the robot's own network at the true task."""
STUDY_TEACHER = Teacher(answer_model="outcome")
"""The simulated participants of ``interject bots`` (an outcome teacher at the robot's beta, no mistakes)."""


@dataclass(frozen=True)
class DrivingSweepConfig:
    """One driving sweep.

    :param episodes: evaluation episodes per (method, parameter) point.
    :param n_hypotheses: size of the robot's task library.
    :param library_seed: seed of the library's tasks.
    :param seed: seed of the evaluation tasks, the traffic, the expert and the strategies.
    :param beta: precision of the robot's model of the person (the teacher has its own).
    :param duration: episode length [s] (the paper's 40).
    :param model_dir: the robot's network's folder.
    :param teacher: who answers (module docstring); the default is the paper's expert.
    :param tasks: where true tasks come from: ``"prior"``, the network's task prior (the paper's); ``"persona"``,
        the stated-preference tasks of drawn personas (the study's participants).
    :param people_dir: the people model's folder (``people_q`` teachers only).
    :param block_size: drives per simulated participant, with the belief carried over (``episodes`` must be a
        multiple of it).
    :param scenario_seeds: traffic seed of each drive of a block, in order (cycled); empty: drawn per episode.
    :param scenario_order: how a block's ``scenario_seeds`` are ordered, as a protocol's ``episodes.order``
        (:mod:`backend.envs.scenarios`): simulated participant k (the k-th block) drives them in the order the
        server gives the k-th participant to enter when nobody drops out.
    :param order_seed: the protocol's ``episodes.order_seed`` (``shuffled`` orders).
    :param condition_index: the condition's index in the protocol (orders are keyed by it).
    :param safety_steps: policy steps the robot's safety filter looks ahead (:mod:`backend.envs.safety`), as a
        protocol's ``episodes.safety_filter_steps``; 0: the robot executes its own choice (the paper's robot).
    """

    episodes: int = 50
    n_hypotheses: int = 100
    library_seed: int = 1
    seed: int = 0
    beta: float = 10.0
    duration: int = 40
    repeat_rule: RepeatRule = RepeatRule.EXCLUDE
    model_dir: Path = PRETRAINED_DIR
    teacher: Teacher = PAPER_EXPERT
    tasks: Literal["prior", "persona"] = "prior"
    people_dir: Path = PEOPLE_DIR
    block_size: int = 1
    scenario_seeds: tuple[int, ...] = ()
    scenario_order: ScenarioOrder = "fixed"
    order_seed: int = 0
    condition_index: int = 0
    safety_steps: int = 0

    def __post_init__(self) -> None:
        safety_filter(self.safety_steps)  # checks the setting
        if self.block_size < 1 or self.episodes % self.block_size:
            raise ValueError(f"episodes ({self.episodes}) must be a whole number of blocks of {self.block_size}")


@dataclass(frozen=True)
class DrivingEpisode:
    """Outcome of one simulated driving episode."""

    score: float
    queries: int
    crashed: bool
    steps: int
    repetitive: int  # decision steps asking the previous step's question again (analysis.metrics)
    lane_adherence: float = 0.0
    """Share of the 15 Hz sub-steps in the true task's preferred lane (as :mod:`analysis.metrics` over frames)."""
    speed_nonadherence: float = 0.0
    """|mean speed - desired speed| / desired speed over the 15 Hz sub-steps (the paper's measure, a fraction)."""
    priority: str = ""
    """The persona's stated priority (``lane`` or ``speed``) for persona tasks; empty for prior tasks."""
    belief_max: float = 0.0
    """The largest posterior probability of any hypothesis when the drive ended (1 / N: nothing learnt)."""
    mean_speed: float = 0.0
    """[m/s] the ego's mean speed over the drive's 15 Hz sub-steps."""
    substeps: int = 0
    """The drive's 15 Hz sub-steps (weights to pool drives into a block's measures, as the study's metrics do)."""
    overrides: int = 0
    """Policy steps at which the safety filter executed another action than the robot's choice."""


@cache
def _network(model_dir: Path, role: Role = "robot") -> TaskConditionedMLP:
    return load_network(model_dir, role)


@cache
def _prior(model_dir: Path, role: Role = "robot") -> TaskPrior:
    return load_task_prior(model_dir, role)


def expert_config(expert: Literal["q", "bot"], teacher: Teacher | None = None) -> dict:
    """The sweep settings of the CLI's ``--expert`` shortcuts: ``q``, the paper's expert on prior tasks; ``bot``,
    the study's participants on persona tasks; ``teacher`` replaces the shortcut's teacher."""
    if expert == "q":
        return {"teacher": teacher or PAPER_EXPERT, "tasks": "prior"}
    return {"teacher": teacher or STUDY_TEACHER, "tasks": "persona"}


def library_tasks(config: DrivingSweepConfig) -> list[DrivingTask]:
    """The robot's hypotheses: ``n_hypotheses`` samples of the network's prior from ``library_seed``."""
    return sample_tasks(np.random.default_rng(config.library_seed), config.n_hypotheses, _prior(config.model_dir))


def persona_task(rng: np.random.Generator, prior: TaskPrior) -> DrivingTask:
    """The stated-preference task of a persona drawn as ``interject bots`` draws them."""
    return draw_persona(rng).task_under(prior)


def block_persona(config: DrivingSweepConfig, block: int) -> Persona:
    """The persona of simulated participant ``block`` (``tasks="persona"``): the first draw of its block's stream,
    as :func:`run_driving_episode` draws it."""
    return draw_persona(episode_streams(config.seed, block)[0])


def block_seeds(config: DrivingSweepConfig, block: int) -> list[int]:
    """The scenario seeds of simulated participant ``block``'s block, in the order the server would drive them."""
    rng = None
    if config.scenario_order == "shuffled":
        rng = shuffle_generator(config.order_seed, block, config.condition_index)
    return ordered_seeds(config.scenario_seeds, config.scenario_order, block, config.condition_index, rng)


def preview_outcome(env: InterjectHighwayEnv, action: int) -> Outcome:
    """Where ``action``'s one-second preview leaves the car, as a query shows it (the env is left unchanged)."""
    return preview_outcomes(env, action)[-1]


def preview_outcomes(env: InterjectHighwayEnv, action: int) -> list[Outcome]:
    """The car's outcome after each sub-step of ``action``'s preview; the last is the one a query shows."""
    preview = env.preview(action)
    outcomes = [Outcome(lane=sub.lane, speed_m_s=sub.speed, crashed=sub.crashed) for sub in preview.substeps]
    last = preview.substeps[-1]
    outcomes[-1] = Outcome(lane=last.lane, speed_m_s=last.speed, crashed=preview.crashed)
    return outcomes


class TeacherUtilities:
    """The utilities a sweep's teacher compares at the current state (only asked states pay for them)."""

    def __init__(self, config: DrivingSweepConfig, true_task: DrivingTask) -> None:
        self.teacher = config.teacher
        self.task = true_task
        self.features: np.ndarray | None = None
        self.network: TaskConditionedMLP | None = None
        model = self.teacher.answer_model
        if model != "outcome":
            role: Role = "people" if model == "people_q" else "robot"
            directory = config.people_dir if model == "people_q" else config.model_dir
            self.network = _network(directory, role)
            self.features = self.network.task_features(true_task.encode(_prior(directory, role))[None])

    def pair(self, env: InterjectHighwayEnv, obs: np.ndarray, first: int, second: int) -> tuple[float, float]:
        if self.network is None or self.features is None:
            return (
                self.teacher.clip_utility(preview_outcomes(env, first), self.task),
                self.teacher.clip_utility(preview_outcomes(env, second), self.task),
            )
        q_true = self.network.q_from_features(self.network.observation_part(obs), self.features)[0]
        return float(q_true[first]), float(q_true[second])


def run_driving_episode(
    config: DrivingSweepConfig,
    network: TaskConditionedMLP,
    agent: OnlineAgent | None,
    env: InterjectHighwayEnv,
    episode: int,
) -> DrivingEpisode:
    """One episode: the expert knows the true task; the agent acts and asks until a crash or the time limit.

    The true task comes from the episode's block (``episode // block_size``); the agent keeps its belief from
    the block's previous drive. ``agent`` None is the robot that knows the task: the robot's network bound to
    the true task alone, never asking (the known-task reference of :mod:`analysis.compare`).
    """
    block, position = divmod(episode, config.block_size)
    task_rng = episode_streams(config.seed, block)[0]
    _, expert_rng, strategy_rng = episode_streams(config.seed, episode)
    prior = _prior(config.model_dir)
    persona = draw_persona(task_rng) if config.tasks == "persona" else None
    true_task = persona.task_under(prior) if persona is not None else sample_task(task_rng, prior)
    if config.scenario_seeds:
        traffic_seed = block_seeds(config, block)[position % len(config.scenario_seeds)]
    else:  # the block's stream gives each of its drives its own traffic
        for _ in range(position + 1):
            traffic_seed = int(task_rng.integers(2**31))
    if agent is None:
        known = BoundLibrary(network, encode_tasks([true_task], prior))
        agent = OnlineAgent(known, make_discrete_strategy(*NEVER_QUERY), config.beta)
    utilities = TeacherUtilities(config, true_task)
    shield = safety_filter(config.safety_steps)
    obs, _ = env.reset(seed=traffic_seed, options={"task": true_task})
    agent.reset(keep_belief=position > 0)
    score, crashed, steps, overrides = 0.0, False, 0, 0
    asked: list[tuple[int, int, int]] = []
    lanes: list[int] = []
    speeds: list[float] = []

    def first_is_chosen(first: int, second: int, obs: np.ndarray) -> bool:
        return config.teacher.prefers_first(*utilities.pair(env, obs, first, second), expert_rng)

    while True:
        agent.observe(obs)
        decision = agent.decide(strategy_rng)
        while decision.is_query:
            first, second = decision.query_pair
            asked.append((steps, first, second))
            chosen = 0 if first_is_chosen(first, second, obs) else 1
            agent.learn(decision, chosen)
            decision = agent.decide(strategy_rng)
        action = int(decision.action)
        if shield is not None:
            choice = shield.choose(env, agent.expected_q())
            action, overrides = choice.action, overrides + choice.overridden
        obs, reward, terminated, truncated, info = env.step(action)
        score += float(reward)
        steps += 1
        lanes += [sub.lane for sub in info["substeps"]]
        speeds += [sub.speed for sub in info["substeps"]]
        if terminated or truncated:
            crashed = bool(info.get("crashed", False))
            return DrivingEpisode(
                score,
                agent.n_queries,
                crashed,
                steps,
                repetitive_steps(asked),
                lane_adherence=float(np.mean(np.array(lanes) == true_task.preferred_lane)),
                speed_nonadherence=abs(float(np.mean(speeds)) - true_task.desired_speed) / true_task.desired_speed,
                priority=persona.priority if persona is not None else "",
                belief_max=float(agent.belief.posterior().max()),
                mean_speed=float(np.mean(speeds)),
                substeps=len(speeds),
                overrides=overrides,
            )


@dataclass(frozen=True)
class DrivingPoint:
    """A sweep point with the crash rate and repetitive questions the driving CSV adds."""

    point: SweepPoint
    crash_rate: float
    mean_repetitive: float
    episodes: tuple[DrivingEpisode, ...] = ()

    def paired_gain(self, reference: DrivingPoint) -> tuple[float, float]:
        """Mean and standard error of this point's score minus ``reference``'s, episode by episode.

        Every point drives the same tasks and traffic (common random numbers), so the paired difference
        removes the traffic's share of the variance that the per-point standard errors carry.
        """
        if len(self.episodes) != len(reference.episodes):
            raise ValueError("paired gains need points over the same episodes")
        gains = np.array([a.score - b.score for a, b in zip(self.episodes, reference.episodes, strict=True)])
        se = float(gains.std(ddof=1) / np.sqrt(len(gains))) if len(gains) > 1 else 0.0
        return float(gains.mean()), se


#: drives per job of :func:`run_driving_points` (rounded up to whole blocks): a point's drives are split so that a
#: cluster runs them side by side and an interrupted sweep loses at most one chunk's work; results do not depend
#: on it (a test), since every drive's randomness comes from its own (seed, episode) streams
CHUNK_EPISODES = 10


def run_driving_episodes(
    config: DrivingSweepConfig, method: str, param: float, first: int, stop: int
) -> tuple[DrivingEpisode, ...]:
    """Drives ``first`` to ``stop - 1`` of one (method, parameter) point (whole blocks: ``first`` starts one)."""
    if first % config.block_size or not 0 <= first <= stop <= config.episodes:
        raise ValueError(f"drives {first}..{stop} are not whole blocks of the point's {config.episodes}")
    network = _network(config.model_dir)
    agent = None
    if method != KNOWN_TASK[0]:
        library = BoundLibrary(network, encode_tasks(library_tasks(config), _prior(config.model_dir)))
        agent = OnlineAgent(library, make_discrete_strategy(method, param), config.beta, repeat_rule=config.repeat_rule)
    env = InterjectHighwayEnv(
        config={"duration": config.duration, "task_prior": _prior(config.model_dir).name}, fast=True, conditioned=True
    )
    results = tuple(run_driving_episode(config, network, agent, env, k) for k in range(first, stop))
    env.close()
    return results


def driving_point(
    config: DrivingSweepConfig, method: str, param: float, results: tuple[DrivingEpisode, ...]
) -> DrivingPoint:
    """A point's summary from all its drives, in episode order."""
    scores = np.array([r.score for r in results])
    se = float(scores.std(ddof=1) / np.sqrt(len(scores))) if len(scores) > 1 else 0.0
    filtered = config.safety_steps > 0
    rows = tuple(
        EpisodeRow(k, r.queries, r.score, r.crashed, r.belief_max, r.overrides if filtered else None)
        for k, r in enumerate(results)
    )
    queries = float(np.mean([r.queries for r in results]))
    point = SweepPoint(method, float(param), queries, float(scores.mean()), se, len(results), rows)
    crash_rate = float(np.mean([r.crashed for r in results]))
    return DrivingPoint(point, crash_rate, float(np.mean([r.repetitive for r in results])), tuple(results))


def run_driving_point(config: DrivingSweepConfig, method: str, param: float) -> DrivingPoint:
    """Every evaluation episode of one (method, parameter) point, in this process."""
    return driving_point(config, method, param, run_driving_episodes(config, method, param, 0, config.episodes))


def chunks(config: DrivingSweepConfig) -> list[tuple[int, int]]:
    """The (first, stop) drive ranges a point is split into: :data:`CHUNK_EPISODES`, rounded up to whole blocks."""
    size = -(-CHUNK_EPISODES // config.block_size) * config.block_size
    return [(first, min(first + size, config.episodes)) for first in range(0, config.episodes, size)]


def _run_chunk(job: tuple[DrivingSweepConfig, str, float, int, int]) -> tuple[DrivingEpisode, ...]:
    return run_driving_episodes(*job)


def run_driving_points(
    jobs: list[tuple[DrivingSweepConfig, str, float]],
    compute: Compute | None = None,
    desc: str = "driving sweep",
) -> list[DrivingPoint]:
    """Run points on ``compute``'s engine (default: local processes, one per core), in job order; each point's
    drives run as :func:`chunks` of their own, so the results are those of :func:`run_driving_point`.
    ``desc`` names the progress bar, which counts chunks."""
    pieces = [(point, *job, first, stop) for point, job in enumerate(jobs) for first, stop in chunks(job[0])]
    results = run_jobs(_run_chunk, [piece[1:] for piece in pieces], compute, desc=f"{desc} (chunks)")
    drives: list[list[DrivingEpisode]] = [[] for _ in jobs]
    for piece, chunk in zip(pieces, results, strict=True):
        drives[piece[0]].extend(chunk)
    return [driving_point(*job, tuple(found)) for job, found in zip(jobs, drives, strict=True)]


def never_query_point(points: list[DrivingPoint]) -> DrivingPoint | None:
    """The sweep's never-query point (:data:`NEVER_QUERY`), if its grid has one."""
    method, param = NEVER_QUERY
    return next((p for p in points if p.point.method == method and p.point.param == param), None)


def write_driving_csv(points: list[DrivingPoint], out: Path) -> None:
    """One row per (method, parameter), columns :data:`DRIVING_CSV_COLUMNS`.

    The paired gain columns are each point's score minus the never-query point's, episode by episode; they
    are empty when the grid has no never-query point (``random=0``).
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    reference = never_query_point(points)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(DRIVING_CSV_COLUMNS)
        for item in points:
            p = item.point
            gain = item.paired_gain(reference) if reference is not None else None
            writer.writerow(
                [
                    p.method,
                    f"{p.param:.6g}",
                    f"{p.mean_queries:.4f}",
                    f"{p.mean_score:.4f}",
                    f"{p.se_score:.4f}",
                    p.episodes,
                    f"{item.crash_rate:.4f}",
                    f"{item.mean_repetitive:.4f}",
                    f"{gain[0]:.4f}" if gain else "",
                    f"{gain[1]:.4f}" if gain else "",
                ]
            )


def run_driving_sweep(
    config: DrivingSweepConfig,
    grids: dict[str, tuple[float, ...]],
    out: Path,
    plot: Path | None = None,
    compute: Compute | None = None,
) -> list[DrivingPoint]:
    """The sweep over ``grids`` (method -> parameters): CSV, the per-episode table beside it (with the references
    of :mod:`analysis.compare`), and the Pareto plot if ``plot`` is given."""
    jobs = [(config, method, float(p)) for method, params in grids.items() for p in params]
    references = reference_jobs(config, [(method, param) for _, method, param in jobs])
    everything = run_driving_points(jobs + references, compute)
    points = everything[: len(jobs)]
    write_driving_csv(points, out)
    write_episodes([p.point for p in everything], episodes_path(out))
    if plot is not None:
        plot_frontiers([p.point for p in points], plot, title=f"Driving: Boltzmann expert, beta={config.beta:g}")
    return points
