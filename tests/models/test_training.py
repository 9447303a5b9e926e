"""The shared SB3 training harness at tiny sizes: atomic checkpoints, resume of steps, clock and segments."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from models import training


@dataclass(frozen=True)
class TinyHyper:
    learning_starts: int = 10
    net_arch: tuple[int, ...] = (8,)


def tiny_settings(checkpoint_dir: Path, total_steps: int, hyper: TinyHyper = TinyHyper()) -> training.RunSettings:
    return training.RunSettings(
        checkpoint_dir=checkpoint_dir,
        total_steps=total_steps,
        checkpoint_every=20,
        n_envs=1,
        fields={"seed": 5, "hyperparameters": training.hyperparameter_record(hyper)},
        progress=False,
    )


def tiny_env():
    from stable_baselines3.common.envs import IdentityEnv
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: Monitor(IdentityEnv(dim=2, ep_length=10))])


def fresh_run(checkpoint_dir: Path, total_steps: int):
    from stable_baselines3 import DQN

    env = tiny_env()
    hyper = TinyHyper()
    model = DQN(
        "MlpPolicy",
        env,
        learning_starts=hyper.learning_starts,
        buffer_size=200,
        policy_kwargs={"net_arch": list(hyper.net_arch)},
        seed=5,
        device="cpu",
    )
    return training.continue_run(model, env, tiny_settings(checkpoint_dir, total_steps), training.RunRecord())


def resumed_run(checkpoint_dir: Path, total_steps: int):
    from stable_baselines3 import DQN

    state = training.read_state(checkpoint_dir)
    training.check_hyperparameters(state, TinyHyper(), checkpoint_dir)
    env = tiny_env()
    model = training.load_checkpoint(DQN, checkpoint_dir, env)
    return training.continue_run(
        model, env, tiny_settings(checkpoint_dir, total_steps), training.RunRecord.resumed(state)
    )


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("run")
    fresh_run(directory, 40)
    return directory


def test_a_run_checkpoints_on_schedule_and_at_its_end(checkpoint):
    state = training.read_state(checkpoint)
    assert state["steps"] == 40 and state["total_steps"] == 40
    assert [entry["steps"] for entry in state["history"]] == [20, 40]
    assert state["seed"] == 5 and state["hyperparameters"] == {"learning_starts": 10, "net_arch": [8]}
    assert state["segments"] == [{"from_steps": 0, "n_envs": 1, "total_steps": 40}]
    assert state["history"][-1]["episodes"] == 4  # episodes of 10 steps
    assert sorted(p.name for p in checkpoint.iterdir()) == sorted(training.CHECKPOINT_FILES)


def test_resume_continues_the_step_count_and_the_clock(checkpoint, tmp_path):
    copy = tmp_path / "resumed"
    shutil.copytree(checkpoint, copy)
    state = training.read_state(copy)
    state["wall_seconds"] = 1000.0  # earlier sessions' time: the resumed clock starts from it
    (copy / training.CHECKPOINT_STATE).write_text(json.dumps(state))
    model = resumed_run(copy, 60)
    assert model.num_timesteps == 60
    assert model.replay_buffer.size() == 60
    resumed = training.read_state(copy)
    assert [entry["steps"] for entry in resumed["history"]] == [20, 40, 60]
    assert resumed["wall_seconds"] >= 1000.0
    assert resumed["history"][-1]["wall_seconds"] >= 1000.0
    assert resumed["segments"] == [
        {"from_steps": 0, "n_envs": 1, "total_steps": 40},
        {"from_steps": 40, "n_envs": 1, "total_steps": 60},
    ]


def test_resume_refuses_other_hyperparameters(checkpoint):
    state = training.read_state(checkpoint)
    with pytest.raises(ValueError, match="other hyperparameters"):
        training.check_hyperparameters(state, replace(TinyHyper(), learning_starts=11), checkpoint)


class _Model:
    """Writes what SB3's save calls would, and can fail half-way through a checkpoint like a kill would."""

    def __init__(self, steps: int, fail_on_buffer: bool = False) -> None:
        self.num_timesteps = steps
        self.fail_on_buffer = fail_on_buffer

    def save(self, path: Path) -> None:
        Path(path).write_text(f"model at {self.num_timesteps}")

    def save_replay_buffer(self, path: Path) -> None:
        if self.fail_on_buffer:
            raise OSError("killed while writing the buffer")
        Path(path).write_text(f"buffer at {self.num_timesteps}")


def test_a_checkpoint_cut_short_leaves_the_previous_one_intact(tmp_path):
    settings = tiny_settings(tmp_path, 100)
    record = training.RunRecord()
    training.save_checkpoint(_Model(20), settings, record)
    with pytest.raises(OSError, match="killed"):
        training.save_checkpoint(_Model(40, fail_on_buffer=True), settings, record)
    assert (tmp_path / training.CHECKPOINT_MODEL).read_text() == "model at 20"
    assert (tmp_path / training.CHECKPOINT_BUFFER).read_text() == "buffer at 20"
    assert training.read_state(tmp_path)["steps"] == 20


def test_a_state_from_before_segments_resumes_as_one_segment():
    state = {"steps": 10, "total_steps": 50, "wall_seconds": 3.0, "history": [{"steps": 10}]}
    record = training.RunRecord.resumed(state)
    assert record.segments == [{"from_steps": 0, "n_envs": 1, "total_steps": 50}]
    assert record.clock.before == 3.0 and record.history == [{"steps": 10}]
    record.start_segment(10, 1, 50)
    assert len(record.segments) == 1  # same envs, same total: the same segment goes on
    record.start_segment(10, 2, 50)
    assert record.segments[-1] == {"from_steps": 10, "n_envs": 2, "total_steps": 50}
