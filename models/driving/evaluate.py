"""Evaluate the task-conditioned driving policy on held-out tasks (``interject evaluate driving``).

For each of M held-out tasks (prior samples from ``task_seed``, not the training draws) the greedy policy
``argmax_a Q(s, a; omega_i)`` drives ``episodes_per_task`` episodes on the same traffic seeds for every task,
recording each step's reward features. From those records:

- own-task figures: mean return under omega_i, crash rate, lane adherence (fraction of simulated time in the
  preferred lane) and speed non-adherence (percentage relative difference between the mean forward speed and
  the desired speed, the paper's user-study measure);
- the task-specificity matrix ``R[i, j]``: mean return of policy omega_i's trajectories under task omega_j,
  computed exactly from the recorded features (:func:`backend.envs.highway.task_reward`). Policy omega_j is
  specific to its task when ``R[j, j]`` exceeds the mean of ``R[i, j]`` over the other policies i.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from backend.compute import Compute, run_jobs
from backend.envs.highway import InterjectHighwayEnv, RewardFeatures, SubStep, task_reward
from backend.envs.safety import SafetyFilter
from backend.envs.tasks import DrivingTask, sample_tasks
from models.driving.artifact import MANIFEST_FILE, PRETRAINED_DIR, Role, load_network, load_task_prior


@dataclass(frozen=True)
class EvaluationConfig:
    """One evaluation run.

    :param n_tasks: held-out tasks.
    :param episodes_per_task: episodes per task, on traffic seeds shared by all tasks.
    :param task_seed: seed of the held-out tasks (training draws tasks from other streams).
    :param traffic_seed: first traffic seed; episode k uses ``traffic_seed + k``.
    :param duration: episode length [s].
    :param role: the role the network's manifest must give it (the robot's library, or the people model).
    """

    n_tasks: int = 200
    episodes_per_task: int = 2
    task_seed: int = 2024
    traffic_seed: int = 10_000
    duration: int = 40
    model_dir: Path = PRETRAINED_DIR
    role: Role = "robot"


@dataclass(frozen=True)
class Trajectory:
    """One greedy episode: its per-step reward features, the ego's 15 Hz sub-steps, and the outcome."""

    features: list[RewardFeatures]
    substeps: list[SubStep]
    crashed: bool

    @property
    def lanes(self) -> np.ndarray:
        """The ego's lane index at every sub-step."""
        return np.array([s.lane for s in self.substeps], dtype=int)

    @property
    def speeds(self) -> np.ndarray:
        """The ego's stored speed [m/s] at every sub-step (what a study's ego frames hold)."""
        return np.array([s.speed for s in self.substeps], dtype=float)

    @property
    def forward_speeds(self) -> np.ndarray:
        """The ego's speed along the road [m/s] at every sub-step."""
        return np.array([s.speed * float(np.cos(s.heading)) for s in self.substeps], dtype=float)


def drive_greedy(
    network, env: InterjectHighwayEnv, task: DrivingTask, traffic_seed: int, safety: SafetyFilter | None = None
) -> Trajectory:
    """One episode of ``task``'s greedy policy ``argmax_a Q(s, a; task)`` (``env`` has the network's prior),
    through ``safety``'s filter when given (:mod:`backend.envs.safety`)."""
    features_row = network.task_features(task.encode(env.prior)[None])
    obs, _ = env.reset(seed=traffic_seed, options={"task": task})
    features: list[RewardFeatures] = []
    substeps: list[SubStep] = []
    while True:
        q = network.q_from_features(network.observation_part(obs), features_row)[0]
        action = int(np.argmax(q)) if safety is None else safety.choose(env, q).action
        obs, _, terminated, truncated, info = env.step(action)
        features.append(info["features"])
        substeps += info["substeps"]
        if terminated or truncated:
            return Trajectory(features, substeps, bool(info["crashed"]))


def _evaluate_task(job: tuple[EvaluationConfig, DrivingTask, list[DrivingTask]]) -> dict:
    """Drive one task's policy on the shared seeds; score its trajectories under every task."""
    config, task, all_tasks = job
    network, prior = load_network(config.model_dir, config.role), load_task_prior(config.model_dir, config.role)
    env = InterjectHighwayEnv(
        config={"duration": config.duration, "task_prior": prior.name}, fast=True, conditioned=True
    )
    trajectories = [drive_greedy(network, env, task, config.traffic_seed + k) for k in range(config.episodes_per_task)]
    env.close()
    returns_under = [
        float(np.mean([sum(task_reward(f, other) for f in t.features) for t in trajectories])) for other in all_tasks
    ]
    own_returns = [sum(task_reward(f, task) for f in t.features) for t in trajectories]
    lanes = np.concatenate([t.lanes for t in trajectories])
    speeds = np.concatenate([t.forward_speeds for t in trajectories])
    return {
        "return": float(np.mean(own_returns)),
        "crash_rate": float(np.mean([t.crashed for t in trajectories])),
        "lane_adherence": float(np.mean(lanes == task.preferred_lane)),
        "speed_non_adherence_percent": float(abs(speeds.mean() - task.desired_speed) / task.desired_speed * 100),
        "returns_under": returns_under,
    }


@dataclass(frozen=True)
class EvaluationSummary:
    """The figures written to the manifest."""

    n_tasks: int
    episodes_per_task: int
    task_seed: int
    mean_return: float
    crash_rate: float
    lane_adherence: float
    speed_non_adherence_percent: float
    specific_fraction: float
    mean_own_minus_others: float


def summarise(config: EvaluationConfig, rows: list[dict]) -> tuple[EvaluationSummary, np.ndarray]:
    """Own-task means and the specificity of each policy from the per-task rows."""
    matrix = np.array([row["returns_under"] for row in rows])
    n = matrix.shape[0]
    others = (matrix.sum(axis=0) - np.diag(matrix)) / max(n - 1, 1)
    own = np.diag(matrix)
    summary = EvaluationSummary(
        n_tasks=n,
        episodes_per_task=config.episodes_per_task,
        task_seed=config.task_seed,
        mean_return=float(np.mean([r["return"] for r in rows])),
        crash_rate=float(np.mean([r["crash_rate"] for r in rows])),
        lane_adherence=float(np.mean([r["lane_adherence"] for r in rows])),
        speed_non_adherence_percent=float(np.mean([r["speed_non_adherence_percent"] for r in rows])),
        specific_fraction=float(np.mean(own > others)),
        mean_own_minus_others=float(np.mean(own - others)),
    )
    return summary, matrix


def evaluate(
    config: EvaluationConfig, compute: Compute | None = None
) -> tuple[EvaluationSummary, np.ndarray, list[dict]]:
    """Run the evaluation on ``compute``'s engine (default: local processes, one per core)."""
    prior = load_task_prior(config.model_dir, config.role)
    tasks = sample_tasks(np.random.default_rng(config.task_seed), config.n_tasks, prior)
    jobs = [(config, task, tasks) for task in tasks]
    rows = run_jobs(_evaluate_task, jobs, compute, desc="evaluate driving")
    summary, matrix = summarise(config, rows)
    return summary, matrix, rows


def write_evaluation(
    summary: EvaluationSummary, matrix: np.ndarray, rows: list[dict], out_dir: Path, manifest_dir: Path | None = None
) -> None:
    """Per-task CSV, the specificity matrix (.npy and heatmap PNG), summary JSON; optionally into the manifest."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    out_dir.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame([{k: v for k, v in row.items() if k != "returns_under"} for row in rows])
    table.index.name = "task"
    table.to_csv(out_dir / "per_task.csv", float_format="%.5f")
    np.save(out_dir / "specificity.npy", matrix)
    (out_dir / "summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(5.5, 4.6), dpi=150)
    image = ax.imshow(matrix - matrix.mean(axis=0, keepdims=True), cmap="RdBu_r")
    ax.set_xlabel("task j (reward)")
    ax.set_ylabel("policy i")
    ax.set_title("return of policy i under task j\n(minus the mean over policies)")
    fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(out_dir / "specificity.png")
    plt.close(fig)
    if manifest_dir is not None:
        path = manifest_dir / MANIFEST_FILE
        manifest = json.loads(path.read_text())
        manifest["evaluation"] = asdict(summary)
        path.write_text(json.dumps(manifest, indent=2) + "\n")
