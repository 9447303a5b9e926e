"""The known-task ceiling drives each participant's stated task on the study's scenarios."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from analysis.data import load_study
from analysis.known_task import KnownTaskError, drive_known_task, known_task_metrics, study_safety_steps
from analysis.metrics import stated_preferences, stated_task, study_prior
from backend.compute import Compute
from backend.envs.tasks import default_task
from tests.analysis.factories import EpisodeSpec, ParticipantSpec, build_database
from tests.devmodel import export_development_network

ORDER = ["ours", "uncertainty", "random"]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return export_development_network(tmp_path_factory.mktemp("dev_model"), seed=3, hidden=16)


def _study(tmp_path) -> str:
    episodes = [EpisodeSpec(condition, block, frames=[(1, 25.0, False)]) for block, condition in enumerate(ORDER)]
    people = [
        ParticipantSpec("speedy", "speed", 1, 27.0, ORDER, episodes=episodes),
        ParticipantSpec("laner", "lane", 2, 22.0, ORDER, episodes=episodes),
    ]
    return build_database(tmp_path / "study.sqlite3", people)


def test_each_participant_gets_the_metric_of_their_priority_from_their_own_drives(tmp_path, model_dir):
    data = load_study(_study(tmp_path))
    rows = known_task_metrics(data, model_dir, Compute(workers=1)).set_index("participant")
    assert rows.loc["speedy", "metric"] == "speed_non_adherence_percent"
    assert rows.loc["laner", "metric"] == "lane_adherence"
    preferences = stated_preferences(data).set_index("participant")
    seeds = sorted(set(data["episodes"]["seed"]))  # each distinct scenario once
    for participant in ("speedy", "laner"):
        task = stated_task(preferences.loc[participant], study_prior(data))
        drives = [drive_known_task((model_dir, task, int(seed), 1.0, 0)) for seed in seeds]
        speeds = np.concatenate([d[0] for d in drives])
        lanes = np.concatenate([d[1] for d in drives])
        assert len(speeds) == 15 * len(seeds)  # one 1 s policy step per drive, 15 sub-steps each
        expected = (
            100 * abs(speeds.mean() - task.desired_speed) / task.desired_speed
            if participant == "speedy"
            else float(np.mean(lanes == task.preferred_lane))
        )
        assert rows.loc[participant, "value"] == pytest.approx(expected)


def test_a_study_run_with_another_network_is_refused(tmp_path, model_dir):
    url = _study(tmp_path)
    with sa.create_engine(url).begin() as connection:
        connection.execute(sa.text("UPDATE episodes SET model_sha256 = :sha"), {"sha": "f" * 64})
    with pytest.raises(KnownTaskError, match="ran with network"):
        known_task_metrics(load_study(url), model_dir, Compute(workers=1))


def test_the_command_writes_the_ceiling_and_the_share_of_each_baselines_gap(tmp_path, model_dir):
    import pandas as pd
    from typer.testing import CliRunner

    from analysis.differences import GAP_COLUMNS
    from analysis.known_task import gap_path, main

    episodes = [EpisodeSpec(condition, block, frames=[(1, 25.0, False)]) for block, condition in enumerate(ORDER)]
    people = [ParticipantSpec(f"laner{k}", "lane", 1 + k, 22.0, ORDER, episodes=episodes) for k in range(3)]
    url = build_database(tmp_path / "study.sqlite3", people)
    out = tmp_path / "known_task.csv"
    app = typer_app(main)
    result = CliRunner().invoke(app, ["--db", url, "--out", str(out), "--model-dir", str(model_dir), "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert len(pd.read_csv(out)) == 3
    shares = pd.read_csv(gap_path(out))
    assert list(shares.columns) == list(GAP_COLUMNS)
    assert set(shares["baseline"]) == {"uncertainty", "random"} and set(shares["metric"]) == {"lane_adherence"}


def typer_app(function):
    import typer

    app = typer.Typer()
    app.command()(function)
    return app


def test_the_ceiling_drives_through_the_studys_safety_filter(model_dir):
    """Seed 11 crashes this network's default-task drive after 6 s; the filter the study's protocol sets drives
    it to the end, and seeds where it never vetoes are the same drive either way."""
    task = default_task()
    plain, filtered = (drive_known_task((model_dir, task, 11, 8.0, steps)) for steps in (0, 2))
    assert (len(plain[0]), len(filtered[0])) == (90, 120)
    assert drive_known_task((model_dir, task, 0, 8.0, 0)) == drive_known_task((model_dir, task, 0, 8.0, 2))


def test_the_studys_filter_setting_is_read_from_its_stored_protocol():
    assert study_safety_steps("slug: s\nepisodes:\n  per_condition: 5\n  safety_filter_steps: 2\n") == 2
    assert study_safety_steps("slug: s\nepisodes:\n  per_condition: 5\n") == 0
    assert study_safety_steps("slug: study\n") == 0
    assert study_safety_steps("") == 0
