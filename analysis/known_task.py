"""What the study's network does when it knows each participant's stated task: the ceiling of adherence.

No querying method can make the car adhere to a participant's speed or lane better than the network's own
greedy policy for that participant's task does, up to chance: learning the task only moves the robot toward
that policy. This drives every participant's stated task (:func:`analysis.metrics.stated_task`) with the greedy
task-conditioned policy on the study's own scenarios (each distinct episode seed and duration of the
participant's completed study episodes, once) and measures speed non-adherence (speed-first participants) and
lane adherence (lane-first participants) over the ego's 15 Hz sub-steps, as :mod:`analysis.metrics` does over
the stored ego frames. The network must be the one the study ran with (``model_sha256`` of its episodes).

Run: ``python -m analysis.known_task --db sqlite:///study.sqlite3 --out known_task.csv``. Next to the CSV it
writes ``<stem>_gap.csv``: the share of each baseline's gap to the ceiling that the proposed method closes, with
its 95% interval (:func:`analysis.differences.gap_shares`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import pandas as pd
import typer
import yaml

from analysis.data import StudyData, load_study
from analysis.differences import gap_shares
from analysis.metrics import participant_metrics, stated_by_participant, stated_task, study_episodes, study_prior
from analysis.report import proposed_and_baselines
from backend.compute import Compute, ComputeSettings, run_jobs
from backend.envs.highway import InterjectHighwayEnv
from backend.envs.safety import safety_filter
from backend.envs.tasks import DrivingTask
from models.driving.artifact import PRETRAINED_DIR, load_network, load_task_prior, read_manifest
from models.driving.evaluate import drive_greedy


class KnownTaskError(ValueError):
    """The study ran with another network than the one given."""


def drive_known_task(job: tuple[Path, DrivingTask, int, float, int]) -> tuple[list[float], list[int]]:
    """The ego's speeds [m/s] and lanes over the sub-steps of one greedy drive of ``task`` on scenario ``seed``,
    through the study's safety filter (``safety_steps``; 0: none) as the study's robot drove."""
    model_dir, task, seed, duration_s, safety_steps = job
    network, prior = load_network(model_dir), load_task_prior(model_dir)
    env = InterjectHighwayEnv(config={"duration": duration_s, "task_prior": prior.name}, conditioned=True)
    trajectory = drive_greedy(network, env, task, seed, safety_filter(safety_steps))
    env.close()
    return trajectory.speeds.tolist(), trajectory.lanes.tolist()


def study_safety_steps(protocol_text: str) -> int:
    """The study protocol's ``episodes.safety_filter_steps`` (0 where it has none): the ceiling drives as its
    robot did. Read from the stored text alone, so studies of older protocol versions read as unfiltered."""
    protocol = yaml.safe_load(protocol_text) or {}
    episodes = protocol.get("episodes") if isinstance(protocol, dict) else None
    return int(episodes.get("safety_filter_steps", 0)) if isinstance(episodes, dict) else 0


def known_task_metrics(
    data: StudyData, model_dir: Path = PRETRAINED_DIR, compute: Compute | None = None
) -> pd.DataFrame:
    """One row per participant with a usable stated task: ``participant, priority, metric, value``."""
    sha = read_manifest(model_dir)["sha256"]
    ran_with = set(data["episodes"]["model_sha256"].dropna())
    if ran_with and ran_with != {sha}:
        raise KnownTaskError(f"the study ran with network {sorted(ran_with)}, not {sha} from {model_dir}")
    prior, network_prior = study_prior(data), load_task_prior(model_dir)
    if prior != network_prior:
        raise KnownTaskError(f"the study's task prior is {prior.name!r}, the network's {network_prior.name!r}")
    safety_steps = study_safety_steps(data.protocol_text)
    episodes = study_episodes(data).merge(data["episodes"][["id", "seed"]], left_on="episode_id", right_on="id")
    preferences = stated_by_participant(data)
    people, jobs = [], []
    for participant, group in episodes.groupby("participant", sort=True):
        task = stated_task(preferences[participant], prior) if participant in preferences else None
        if task is None:
            continue
        scenarios = sorted(set(zip(group["seed"].astype(int), group["duration_s"].astype(float), strict=True)))
        people.append((participant, task, preferences[participant]["priority"], len(scenarios)))
        jobs += [(model_dir, task, seed, duration, safety_steps) for seed, duration in scenarios]
    drives = iter(run_jobs(drive_known_task, jobs, compute, desc="known-task drives"))
    rows = []
    for participant, task, priority, count in people:
        speeds, lanes = [], []
        for _ in range(count):
            drive_speeds, drive_lanes = next(drives)
            speeds += drive_speeds
            lanes += drive_lanes
        if priority == "speed":
            value = 100.0 * abs(float(np.mean(speeds)) - task.desired_speed) / task.desired_speed
            rows.append((participant, priority, "speed_non_adherence_percent", value))
        elif priority == "lane":
            rows.append(
                (participant, priority, "lane_adherence", float(np.mean(np.array(lanes) == task.preferred_lane)))
            )
    return pd.DataFrame(rows, columns=["participant", "priority", "metric", "value"])


def gap_path(out: Path) -> Path:
    """Where :func:`main` writes the gap shares beside the ceiling's CSV."""
    return out.with_name(f"{out.stem}_gap.csv")


def main(
    db: Annotated[str, typer.Option(help="Study database URL, or an export zip or folder.")],
    out: Annotated[Path, typer.Option(help="CSV file, one row per participant.")],
    model_dir: Annotated[Path, typer.Option(help="The network the study ran with.")] = PRETRAINED_DIR,
    workers: Annotated[int, typer.Option(help="Worker processes (0 = one per core).")] = 0,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address (default: INTERJECT_SCHEDULER; unset: local).")
    ] = None,
) -> None:
    """Write the known-task ceiling per participant and print its mean ± SE per metric."""
    compute = ComputeSettings().compute(workers, scheduler)
    data = load_study(db)
    rows = known_task_metrics(data, model_dir, compute)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows.to_csv(out, index=False, float_format="%.6f")
    roles = proposed_and_baselines(data)
    if roles is not None:
        shares = gap_shares(participant_metrics(data), rows, *roles)
        shares.to_csv(gap_path(out), index=False, float_format="%.6g")
        typer.echo(shares.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    for metric, values in rows.groupby("metric")["value"]:
        se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
        typer.echo(f"{metric}: {values.mean():.4g} ± {se:.2g} (n = {len(values)})")


if __name__ == "__main__":
    typer.run(main)
