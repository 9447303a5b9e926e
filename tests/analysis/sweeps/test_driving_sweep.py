"""The driving sweep on a development network (seeded random weights, labelled as such): it runs end to end,
is reproducible from its seeds, and shares its episodes across methods; the committed sweep of the shipped
network meets issue 4's conditions."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.compare import write_episodes
from analysis.pareto import dominance_violations, read_points
from analysis.sweeps import driving
from analysis.sweeps.driving import (
    DRIVING_CSV_COLUMNS,
    NEVER_QUERY,
    DrivingSweepConfig,
    expert_config,
    run_driving_point,
    write_driving_csv,
)
from analysis.teacher import Teacher
from backend.compute import Compute
from tests.devmodel import export_development_network


@pytest.fixture(scope="module")
def dev_model_dir(tmp_path_factory):
    return export_development_network(tmp_path_factory.mktemp("dev_model"), seed=0, hidden=32)


def config(model_dir, **overrides) -> DrivingSweepConfig:
    return DrivingSweepConfig(**{"episodes": 2, "n_hypotheses": 12, "duration": 3, "model_dir": model_dir, **overrides})


def test_point_is_reproducible_and_counts_queries(dev_model_dir):
    first = run_driving_point(config(dev_model_dir), "random", 1.0)
    again = run_driving_point(config(dev_model_dir), "random", 1.0)
    assert first == again
    assert first.point.mean_queries >= 3  # p = 1 asks at every decision (3 steps per episode)
    assert 0.0 <= first.mean_repetitive <= 2  # at most every step after the first repeats its predecessor
    silent = run_driving_point(config(dev_model_dir), "random", 0.0)
    assert silent.point.mean_queries == 0.0 and silent.mean_repetitive == 0.0
    assert 0.0 <= silent.crash_rate <= 1.0


def test_methods_that_never_ask_drive_the_same_episodes(dev_model_dir):
    never = [run_driving_point(config(dev_model_dir), m, p) for m, p in (("evoi", 1e9), ("uncertainty", 1e9))]
    assert never[0].point.mean_score == never[1].point.mean_score
    assert never[0].crash_rate == never[1].crash_rate


def test_cli_writes_the_csv(dev_model_dir, tmp_path):
    out = tmp_path / "driving.csv"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "sweep",
            "driving",
            "--out",
            str(out),
            "--episodes",
            "1",
            "--hypotheses",
            "5",
            "--duration",
            "2",
            "--workers",
            "1",
            "--model-dir",
            str(dev_model_dir),
            "--grid",
            "evoi=0.01",
            "--grid",
            "uncertainty=0.1",
            "--grid",
            "random=0.5",
        ],
        check=True,
        capture_output=True,
    )
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == DRIVING_CSV_COLUMNS
    assert [r["method"] for r in rows] == ["evoi", "uncertainty", "random"]
    assert all(r["paired_gain"] == "" for r in rows)  # no never-query point in this grid


def test_paired_gains_are_episode_by_episode_differences_to_the_never_query_point(dev_model_dir, tmp_path):
    points = [run_driving_point(config(dev_model_dir, episodes=3), m, p) for m, p in (("random", 1.0), NEVER_QUERY)]
    asking, never = points
    gains = [a.score - b.score for a, b in zip(asking.episodes, never.episodes, strict=True)]
    gain, se = asking.paired_gain(never)
    assert gain == pytest.approx(asking.point.mean_score - never.point.mean_score)
    assert se == pytest.approx(np.std(gains, ddof=1) / np.sqrt(3))
    assert never.paired_gain(never) == (0.0, 0.0)
    out = tmp_path / "driving.csv"
    write_driving_csv(points, out)
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert float(rows[0]["paired_gain"]) == pytest.approx(gain, abs=1e-4)
    assert float(rows[0]["se_paired_gain"]) == pytest.approx(se, abs=1e-4)
    assert float(rows[1]["paired_gain"]) == 0.0


def test_bot_expert_draws_persona_tasks_and_answers_by_the_previews_outcomes(dev_model_dir):
    from analysis.bots.choice import outcome_utility
    from analysis.bots.persona import draw_persona
    from analysis.sweeps.driving import (
        episode_streams,
        library_tasks,
        persona_task,
        preview_outcome,
        run_driving_episode,
    )
    from backend.agent import OnlineAgent
    from backend.envs.highway import InterjectHighwayEnv
    from backend.envs.tasks import encode_tasks
    from backend.querying import make_discrete_strategy
    from models.driving.artifact import load_network, load_task_prior
    from models.mlp import BoundLibrary

    prior = load_task_prior(dev_model_dir)
    assert persona_task(np.random.default_rng(5), prior) == draw_persona(np.random.default_rng(5)).task

    cfg = config(dev_model_dir, **expert_config("bot", Teacher(beta=1e6)), beta=1e6)  # a near-deterministic bot
    network = load_network(dev_model_dir)
    env = InterjectHighwayEnv(config={"duration": cfg.duration, "task_prior": prior.name}, fast=True, conditioned=True)
    agent = OnlineAgent(
        BoundLibrary(network, encode_tasks(library_tasks(cfg), prior)), make_discrete_strategy("random", 1.0), cfg.beta
    )
    true_task = persona_task(episode_streams(cfg.seed, 0)[0], prior)
    answers = []
    learn = agent.learn

    def recording_learn(decision, chosen):
        before = env.snapshot().state["time"]
        first, second = (preview_outcome(env, int(a)) for a in decision.pair)
        assert env.snapshot().state["time"] == before  # previews leave the env where it was
        answers.append((outcome_utility(first, true_task) - outcome_utility(second, true_task), chosen))
        learn(decision, chosen)

    agent.learn = recording_learn
    run_driving_episode(cfg, network, agent, env, 0)
    assert any(abs(gap) > 1e-3 for gap, _ in answers)  # some questions have a clear answer
    for utility_gap, chosen in answers:
        if abs(utility_gap) > 1e-3:
            assert chosen == (0 if utility_gap > 0 else 1)
    assert run_driving_point(cfg, "random", 1.0) == run_driving_point(cfg, "random", 1.0)


# -- the committed sweep (analysis/results/driving/README.md has the command) -----------------------------------

RESULTS = Path(__file__).resolve().parents[3] / "analysis" / "results" / "driving"
#: The paper protocol's EVOI threshold when the sweep ran (calibrated drive by drive; the grid is
#: c x {1/25, 1/5, 1, 5, 25}); analysis/results/driving/README.md.
SWEEP_CALIBRATED_C = 0.005233
#: Drives per point of the committed sweep (issue 21: ten times the first sweep's 50)
SWEEP_DRIVES = 500
#: Drives of the calibrated row that CI regenerates (ci_subset): the first ones, which are the same drives
#: at any number of episodes (each episode's tasks, traffic and answers come from its own index).
CI_DRIVES = 5


def committed_rows() -> list[dict[str, str]]:
    with (RESULTS / "sweep.csv").open() as handle:
        return list(csv.DictReader(handle))


def calibrated_evoi_row(rows: list[dict[str, str]]) -> dict[str, str]:
    """The EVOI row at the calibrated c of the sweep (:data:`SWEEP_CALIBRATED_C`)."""
    (row,) = [r for r in rows if r["method"] == "evoi" and float(r["param"]) == pytest.approx(SWEEP_CALIBRATED_C)]
    return row


def committed_drives() -> list[dict[str, str]]:
    """The calibrated EVOI row's drives, one row each (analysis/results/driving/calibrated_evoi_episodes.csv)."""
    with (RESULTS / "calibrated_evoi_episodes.csv").open() as handle:
        return list(csv.DictReader(handle))


def test_the_committed_drives_are_the_calibrated_rows():
    row, drives = calibrated_evoi_row(committed_rows()), committed_drives()
    assert [int(d["episode"]) for d in drives] == list(range(int(row["episodes"])))
    assert {float(d["param"]) for d in drives} == {float(row["param"])}
    assert np.mean([float(d["score"]) for d in drives]) == pytest.approx(float(row["mean_score"]), abs=1e-4)
    assert np.mean([int(d["queries"]) for d in drives]) == pytest.approx(float(row["mean_queries"]), abs=1e-4)
    assert np.mean([int(d["crashed"]) for d in drives]) == pytest.approx(float(row["crash_rate"]), abs=1e-4)


@pytest.mark.expensive
@pytest.mark.ci_subset
def test_the_calibrated_evoi_rows_first_drives_regenerate():
    # The committed row's regeneration at its smallest size: the same first drives, question for question. Another
    # CPU's BLAS kernel may round a near-tie of two actions the other way and change one drive from there on, so
    # one of the five may differ; a broken road, network or strategy changes them all.
    from models.driving.artifact import PRETRAINED_DIR

    expected = committed_drives()[:CI_DRIVES]
    point = run_driving_point(
        DrivingSweepConfig(model_dir=PRETRAINED_DIR, episodes=CI_DRIVES), "evoi", SWEEP_CALIBRATED_C
    )
    same = [
        (drive.queries, int(drive.crashed), drive.steps)
        == (int(row["queries"]), int(row["crashed"]), int(row["steps"]))
        and drive.score == pytest.approx(float(row["score"]), abs=1e-3)
        for drive, row in zip(point.episodes, expected, strict=True)
    ]
    assert sum(same) >= CI_DRIVES - 1, same


def test_the_committed_sweep_has_evois_frontier_above_both_baselines():
    points = read_points(RESULTS / "sweep.csv")
    assert (RESULTS / "sweep.png").stat().st_size > 0
    assert {p.episodes for p in points} == {SWEEP_DRIVES}
    never = [p for p in points if (p.method, p.param) == NEVER_QUERY]
    # every method's frontier starts at never asking (EVOI at an infinite cost is that agent; analysis.compare's
    # curves start there too): EVOI's largest c still asked 2 questions in 500 drives, 0.004 per drive
    ours = [p for p in points if p.method == "evoi"] + never
    for baseline in ("uncertainty", "random"):
        # no baseline point scores above EVOI's frontier at its number of queries, not even within its SE
        assert dominance_violations(ours, [p for p in points if p.method == baseline], tolerance_se=0.0) == []


def test_evoi_at_its_calibrated_c_beats_the_never_query_agent():
    rows = committed_rows()
    (never,) = [r for r in rows if (r["method"], float(r["param"])) == NEVER_QUERY]
    ours = calibrated_evoi_row(rows)
    assert float(ours["mean_score"]) > float(never["mean_score"])
    assert float(ours["paired_gain"]) > 2 * float(ours["se_paired_gain"])  # on the same 500 drives


@pytest.mark.expensive
def test_the_calibrated_evoi_row_regenerates():
    # Same episodes, same seeds; numpy's matrix products may round differently on another CPU's BLAS kernel,
    # which can flip a near-tie of two actions, so the score is compared within a tenth of its SE.
    from models.driving.artifact import PRETRAINED_DIR

    expected = calibrated_evoi_row(committed_rows())
    config = DrivingSweepConfig(model_dir=PRETRAINED_DIR, episodes=SWEEP_DRIVES)
    (point,) = driving.run_driving_points([(config, "evoi", float(expected["param"]))], Compute())  # every core
    assert point.point.mean_queries == pytest.approx(float(expected["mean_queries"]), abs=0.1)
    assert point.point.mean_score == pytest.approx(float(expected["mean_score"]), abs=0.1 * float(expected["se_score"]))


def test_blocks_keep_the_task_and_the_belief_across_their_drives(dev_model_dir, monkeypatch):
    from backend.agent import OnlineAgent
    from backend.envs.highway import InterjectHighwayEnv

    resets, tasks, seeds = [], [], []
    agent_reset, env_reset = OnlineAgent.reset, InterjectHighwayEnv.reset

    def recording_agent_reset(self, keep_belief=False):
        resets.append(keep_belief)
        agent_reset(self, keep_belief)

    def recording_env_reset(self, *, seed=None, options=None):
        if options and "task" in options:  # an episode's reset (highway-env also resets on construction)
            seeds.append(seed)
            tasks.append(options["task"])
        return env_reset(self, seed=seed, options=options)

    monkeypatch.setattr(OnlineAgent, "reset", recording_agent_reset)
    monkeypatch.setattr(InterjectHighwayEnv, "reset", recording_env_reset)
    blocks = config(dev_model_dir, episodes=4, block_size=2, scenario_seeds=(7, 8), **expert_config("bot"))
    run_driving_point(blocks, "random", 1.0)
    assert resets == [False, True, False, True]  # the belief carries over within a block only
    assert tasks[0] == tasks[1] != tasks[2] == tasks[3]  # one participant per block
    assert seeds == [7, 8, 7, 8]  # the protocol's scenarios, in order

    resets.clear(), tasks.clear(), seeds.clear()
    run_driving_point(config(dev_model_dir, episodes=4, block_size=2), "random", 1.0)
    assert tasks[0] == tasks[1] and len(set(seeds)) == 4  # drawn traffic differs from drive to drive
    with pytest.raises(ValueError, match="whole number of blocks"):
        config(dev_model_dir, episodes=3, block_size=2)


def test_blocks_of_one_are_the_plain_episodes(dev_model_dir):
    plain = run_driving_point(config(dev_model_dir, episodes=3), "evoi", 0.01)
    assert run_driving_point(config(dev_model_dir, episodes=3, block_size=1), "evoi", 0.01) == plain


@pytest.mark.parametrize("order", ["fixed", "shuffled", "latin_square"])
def test_simulated_blocks_drive_the_seeds_in_the_servers_order(order):
    from analysis.sweeps.driving import block_seeds
    from backend.server.protocol.loader import load_protocol

    paper = load_protocol(RESULTS.parents[2] / "study_protocols" / "paper_driving_study.yaml").protocol
    paper = paper.model_copy(update={"episodes": paper.episodes.model_copy(update={"order": order})})
    seeds = paper.seeds_for(0)
    for condition in range(len(paper.conditions)):
        simulation = DrivingSweepConfig(
            block_size=5, episodes=5, scenario_seeds=tuple(seeds), scenario_order=order, condition_index=condition
        )
        for participant in range(12):  # more than the Latin square's 10 rows
            served = [seeds[i] for i in paper.scenario_order_for(condition, participant)]
            assert block_seeds(simulation, participant) == served


def test_the_safety_filter_replaces_the_crashing_action_and_records_it(dev_model_dir, tmp_path):
    """Episode 1 of these seeds crashes the development network's never-asking robot; the filter's one override
    saves it, and the per-episode table gets an ``overrides`` column only when a filter ran."""
    plain = run_driving_point(config(dev_model_dir, episodes=6, duration=8), "random", 0.0)
    filtered = run_driving_point(config(dev_model_dir, episodes=6, duration=8, safety_steps=2), "random", 0.0)
    assert [r.crashed for r in plain.point.rows] == [False, True, False, False, False, False]
    assert [r.overrides for r in plain.point.rows] == [None] * 6
    assert [r.crashed for r in filtered.point.rows] == [False] * 6
    assert [r.overrides for r in filtered.point.rows] == [0, 1, 0, 0, 0, 0]
    assert [e.steps for e in filtered.episodes] == [8] * 6
    plain_table = pd.read_csv(write_episodes([plain.point], tmp_path / "plain.csv"))
    filtered_table = pd.read_csv(write_episodes([filtered.point], tmp_path / "filtered.csv"))
    assert "overrides" not in plain_table.columns
    assert filtered_table["overrides"].tolist() == [0, 1, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="0 \\(off\\) or more"):
        config(dev_model_dir, safety_steps=-1)


@pytest.mark.parametrize(("episodes", "block_size", "chunk", "expected"), [(5, 1, 2, 3), (6, 2, 3, 2)])
def test_points_run_in_chunks_of_whole_blocks_give_the_points_run_whole(
    dev_model_dir, monkeypatch, episodes, block_size, chunk, expected
):
    """A point's drives split into jobs of whole blocks (a cluster runs them side by side) are the same drives:
    each drive's randomness is its own, and a block's belief never crosses a chunk."""
    monkeypatch.setattr(driving, "CHUNK_EPISODES", chunk)
    cfg = config(dev_model_dir, episodes=episodes, block_size=block_size)
    assert len(driving.chunks(cfg)) == expected
    assert all(first % block_size == 0 for first, _ in driving.chunks(cfg))
    jobs = [(cfg, "random", 0.5), (cfg, "evoi", 0.01)]
    assert driving.run_driving_points(jobs, Compute(workers=1)) == [run_driving_point(*job) for job in jobs]
    with pytest.raises(ValueError, match="whole blocks"):
        driving.run_driving_episodes(cfg, "random", 0.5, 0, episodes + 1)
