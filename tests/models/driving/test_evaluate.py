"""Evaluation of the driving policy on a development network (seeded random weights, labelled as such)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from backend.compute import Compute
from backend.envs.highway import InterjectHighwayEnv, task_reward
from backend.envs.tasks import sample_tasks
from models.driving.artifact import load_network
from models.driving.evaluate import EvaluationConfig, drive_greedy, evaluate, write_evaluation
from tests.devmodel import export_development_network


@pytest.fixture(scope="module")
def dev_model_dir(tmp_path_factory):
    return export_development_network(tmp_path_factory.mktemp("dev_model"), seed=1, hidden=16)


def test_specificity_matrix_scores_each_trajectory_under_every_task(dev_model_dir, tmp_path):
    config = EvaluationConfig(n_tasks=3, episodes_per_task=1, duration=3, model_dir=dev_model_dir)
    summary, matrix, rows = evaluate(config, Compute(workers=1))
    assert matrix.shape == (3, 3)
    tasks = sample_tasks(np.random.default_rng(config.task_seed), 3)
    network = load_network(dev_model_dir)
    env = InterjectHighwayEnv(config={"duration": 3}, conditioned=True)
    trajectory = drive_greedy(network, env, tasks[1], config.traffic_seed)
    for j, task in enumerate(tasks):
        assert matrix[1, j] == pytest.approx(sum(task_reward(f, task) for f in trajectory.features))
    assert rows[1]["return"] == pytest.approx(matrix[1, 1])
    assert summary.n_tasks == 3 and 0.0 <= summary.specific_fraction <= 1.0
    write_evaluation(summary, matrix, rows, tmp_path / "eval", manifest_dir=dev_model_dir)
    manifest = json.loads((dev_model_dir / "manifest.json").read_text())
    assert manifest["evaluation"]["n_tasks"] == 3
    assert (tmp_path / "eval" / "specificity.png").stat().st_size > 0
    np.testing.assert_array_equal(np.load(tmp_path / "eval" / "specificity.npy"), matrix)


def test_the_people_model_is_evaluated_only_as_the_people_model(tmp_path):
    from models.driving.artifact import WrongRoleError

    people_dir = export_development_network(tmp_path / "people", seed=3, hidden=16, role="people")
    config = EvaluationConfig(n_tasks=2, episodes_per_task=1, duration=2, model_dir=people_dir)
    with pytest.raises(WrongRoleError):
        evaluate(config, Compute(workers=1))  # the default role is the robot's library
    summary, matrix, _ = evaluate(dataclasses.replace(config, role="people"), Compute(workers=1))
    assert summary.n_tasks == 2 and matrix.shape == (2, 2)
