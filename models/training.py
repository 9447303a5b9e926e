"""The harness every stable-baselines3 run shares: checkpoints, resume, the run clock and the history.

A training script (``models/driving/train.py``, ``models/pushing/train.py``) keeps what is its own: the
hyperparameters, the env factories and the model it builds. It hands the model and its envs to
:func:`continue_run`, which spans the rest of the run in one ``learn`` call (so SB3's schedules are measured
against the whole run, also after a resume: ``reset_num_timesteps=False`` keeps the step count) and
checkpoints every ``checkpoint_every`` environment steps.

A checkpoint is three files in one folder: the model with its optimizer state (``model.zip``), the replay
buffer (``replay_buffer.pkl``) and a JSON state (``state.json``: steps, the run's total, the script's own
fields such as seed and hyperparameters, the wall time over all sessions, the history of progress records
and the segments where the number of envs or the total changed). Each file is written under a temporary
name and renamed into place, so a kill mid-write leaves the previous checkpoint's files intact.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_BUFFER = "replay_buffer.pkl"
CHECKPOINT_STATE = "state.json"
CHECKPOINT_FILES = (CHECKPOINT_MODEL, CHECKPOINT_BUFFER, CHECKPOINT_STATE)
TEMPORARY_PREFIX = "tmp_"


@dataclass
class RunClock:
    """Wall time of a run across sessions: what earlier sessions spent plus this one's elapsed time."""

    before: float = 0.0
    started: float = field(default_factory=time.time)

    def total(self) -> float:
        return self.before + time.time() - self.started


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """The options of every training run; a script's ``TrainConfig`` adds its own and gives the defaults."""

    total_steps: int
    """Environment steps (over all envs) to reach; a resumed run continues up to this total."""
    checkpoint_dir: Path
    """Where checkpoints go (and are read from with ``resume``)."""
    checkpoint_every: int
    """Environment steps between checkpoints."""
    seed: int = 0
    """Seed of the networks, the exploration and the episodes."""
    resume: bool = False
    """Continue from the checkpoint in ``checkpoint_dir``."""
    progress: bool = True
    """Show a progress bar."""

    def run_settings(self, n_envs: int, fields: Mapping[str, Any]) -> RunSettings:
        """The harness's view of this run on ``n_envs`` envs, with the script's own state entries."""
        return RunSettings(
            checkpoint_dir=self.checkpoint_dir,
            total_steps=self.total_steps,
            checkpoint_every=self.checkpoint_every,
            n_envs=n_envs,
            fields=fields,
            progress=self.progress,
        )


@dataclass(frozen=True)
class RunSettings:
    """What the harness needs to know of one run (each script's ``TrainConfig`` gives it)."""

    checkpoint_dir: Path
    """Where checkpoints go (and are read from on a resume)."""
    total_steps: int
    """Environment steps (over all envs) to reach."""
    checkpoint_every: int
    """Environment steps between checkpoints."""
    n_envs: int
    """Parallel environments of this session."""
    fields: Mapping[str, Any]
    """The script's own entries of the JSON state (seed, hyperparameters, task prior, env configuration)."""
    progress: bool = True
    """Show a progress bar."""


@dataclass
class RunRecord:
    """What a run carries across sessions besides model and buffer: its clock, history and segments."""

    clock: RunClock = field(default_factory=RunClock)
    history: list[dict] = field(default_factory=list)
    segments: list[dict] = field(default_factory=list)

    @classmethod
    def resumed(cls, state: Mapping[str, Any]) -> RunRecord:
        """The record of a checkpoint's state; a state from before segments were kept had one segment."""
        segments = state.get("segments") or [
            {"from_steps": 0, "n_envs": state.get("n_envs", 1), "total_steps": state["total_steps"]}
        ]
        return cls(RunClock(before=state["wall_seconds"]), list(state["history"]), list(segments))

    def start_segment(self, from_steps: int, n_envs: int, total_steps: int) -> None:
        """Note where the envs or the run's total (and so the exploration schedule) changed, if they did."""
        segment = {"from_steps": from_steps, "n_envs": n_envs, "total_steps": total_steps}
        last = self.segments[-1] if self.segments else None
        if last is None or any(last.get(key) != segment[key] for key in ("n_envs", "total_steps")):
            self.segments.append(segment)


def hyperparameter_record(hyper: Any) -> dict[str, Any]:
    """A hyperparameter dataclass as the JSON state stores it (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(hyper).items()}


def read_state(checkpoint_dir: Path) -> dict[str, Any]:
    """The JSON state of the checkpoint in ``checkpoint_dir``."""
    state: dict[str, Any] = json.loads((checkpoint_dir / CHECKPOINT_STATE).read_text())
    return state


def check_hyperparameters(state: Mapping[str, Any], hyper: Any, checkpoint_dir: Path) -> None:
    """Refuse to resume a checkpoint with other hyperparameters than it was trained with."""
    if state["hyperparameters"] != hyperparameter_record(hyper):
        raise ValueError(f"the checkpoint in {checkpoint_dir} was trained with other hyperparameters")


def episode_summary(model: Any) -> dict[str, Any]:
    """Mean return, length and (where the env reports it) success rate of the recent episodes SB3 keeps."""
    infos = list(model.ep_info_buffer or [])
    successes = list(model.ep_success_buffer or [])
    summary: dict[str, Any] = {"episodes": len(infos)}
    if infos:
        summary["mean_return"] = float(np.mean([i["r"] for i in infos]))
        summary["mean_length"] = float(np.mean([i["l"] for i in infos]))
    if successes:
        summary["success_rate"] = float(np.mean(successes))
    return summary


def progress_record(model: Any, clock: RunClock) -> dict[str, Any]:
    """One line of the training history: steps, cumulative wall time and recent episode statistics."""
    return {"steps": int(model.num_timesteps), "wall_seconds": round(clock.total(), 1), **episode_summary(model)}


def save_checkpoint(model: Any, settings: RunSettings, record: RunRecord) -> None:
    """Model (with optimizer), replay buffer and state, each under a temporary name, then all renamed."""
    directory = settings.checkpoint_dir
    directory.mkdir(parents=True, exist_ok=True)
    model.save(directory / (TEMPORARY_PREFIX + CHECKPOINT_MODEL))
    model.save_replay_buffer(directory / (TEMPORARY_PREFIX + CHECKPOINT_BUFFER))
    state = {
        "steps": int(model.num_timesteps),
        "total_steps": settings.total_steps,
        "n_envs": settings.n_envs,
        **settings.fields,
        "wall_seconds": round(record.clock.total(), 1),
        "history": record.history,
        "segments": record.segments,
    }
    (directory / (TEMPORARY_PREFIX + CHECKPOINT_STATE)).write_text(json.dumps(state, indent=2) + "\n")
    for name in CHECKPOINT_FILES:
        (directory / (TEMPORARY_PREFIX + name)).replace(directory / name)


def load_checkpoint(algorithm: Any, checkpoint_dir: Path, env: Any, **buffer_options: Any) -> Any:
    """The checkpoint's model of ``algorithm`` (an SB3 class) bound to ``env``, with its replay buffer."""
    model = algorithm.load(checkpoint_dir / CHECKPOINT_MODEL, env=env, device="cpu")
    model.load_replay_buffer(checkpoint_dir / CHECKPOINT_BUFFER, **buffer_options)
    return model


def checkpoint_callback(settings: RunSettings, record: RunRecord) -> Any:
    """An SB3 callback that checkpoints every ``settings.checkpoint_every`` environment steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    every = settings.checkpoint_every

    class Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_saved = -1

        def _on_training_start(self) -> None:
            self.last_saved = self.model.num_timesteps // every

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # After the rollout's transitions are in the replay buffer (on_step comes before they are stored).
            mark = self.model.num_timesteps // every
            if mark > self.last_saved:
                self.last_saved = mark
                record.history.append(progress_record(self.model, record.clock))
                save_checkpoint(self.model, settings, record)

    return Checkpoint()


def continue_run(model: Any, env: Any, settings: RunSettings, record: RunRecord) -> Any:
    """Train ``model`` (fresh or resumed) up to the run's total, checkpointing; closes ``env`` at the end."""
    record.start_segment(int(model.num_timesteps), settings.n_envs, settings.total_steps)
    try:
        remaining = settings.total_steps - model.num_timesteps
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                reset_num_timesteps=False,
                progress_bar=settings.progress,
                callback=checkpoint_callback(settings, record),
            )
            if not record.history or record.history[-1]["steps"] != model.num_timesteps:
                record.history.append(progress_record(model, record.clock))
            save_checkpoint(model, settings, record)
    finally:
        env.close()
    return model
