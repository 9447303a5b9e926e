"""Table I and the report from a hand-built database: values, bold marks, formats, byte-stable output."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.data import load_study
from analysis.metrics import by_position, episode_metrics, participant_metrics
from analysis.report import write_report
from analysis.table1 import build_table1, to_latex, to_markdown
from backend.cli import app
from backend.envs.highway import RewardFeatures
from tests.analysis.factories import EpisodeSpec, ParticipantSpec, build_database

ORDER = ["ours", "uncertainty", "random"]


def people(n: int = 8) -> list[ParticipantSpec]:
    rng = np.random.default_rng(5)
    out = []
    for k in range(n):
        likert = {
            "ours": {"drove_well": 6, "important_points": int(rng.integers(5, 8))},
            "uncertainty": {"drove_well": 3, "important_points": int(rng.integers(1, 4))},
            "random": {"drove_well": 3 + k % 2, "important_points": int(rng.integers(1, 4))},
        }
        episodes = [
            EpisodeSpec("ours", 0, frames=[(3, 25.0, False)] * 3, query_decisions=[(0, 0, 0, 1, True)]),
            EpisodeSpec(
                "uncertainty",
                1,
                frames=[(2, 20.0 + k % 3, False)] * 3,
                query_decisions=[(s, 0, 0, 1, True) for s in range(4 + k % 2)],
            ),
            EpisodeSpec("random", 2, frames=[(1, 29.0, False)] * 3, query_decisions=[(1, 0, 2, 3, True)]),
        ]
        out.append(ParticipantSpec(f"p{k}", "speed", 3, 25.0, ORDER, likert, episodes))
    return out


@pytest.fixture
def url(tmp_path):
    return build_database(tmp_path / "study.sqlite3", people())


def test_table1_means_and_best_up_to_significance(url):
    metrics = participant_metrics(load_study(url))
    table = build_table1(metrics, ORDER)
    cells = table.summary.set_index(["condition", "metric"])
    assert cells.loc[("ours", "drove_well"), "mean"] == 6.0
    assert cells.loc[("random", "drove_well"), "mean"] == 3.5
    assert cells.loc[("random", "drove_well"), "se"] == pytest.approx(np.std([3, 4] * 4, ddof=1) / np.sqrt(8))
    assert cells.loc[("ours", "drove_well"), "best"]
    assert not cells.loc[("uncertainty", "drove_well"), "best"]  # 8 of 8 lower: p = 0.0078, Holm keeps < 0.05
    assert cells.loc[("ours", "speed_non_adherence_percent"), "mean"] == 0.0
    assert cells.loc[("ours", "speed_non_adherence_percent"), "best"]  # lower is better
    assert cells.loc[("uncertainty", "repetitive"), "mean"] == pytest.approx(np.mean([3, 4] * 4))
    markdown = to_markdown(table, {"ours": "Ours", "uncertainty": "Uncertainty", "random": "Random"})
    assert markdown.splitlines()[0].startswith("| Method | Important points")
    assert "**6.00 ± 0.00**" in markdown
    latex = to_latex(table)
    assert "\\toprule" in latex and "\\textbf{6.00 $\\pm$ 0.00}" in latex


def test_the_return_under_stated_preferences_follows_the_papers_columns(url, tmp_path):
    assert "Return (stated)" not in to_markdown(build_table1(participant_metrics(load_study(url)), ORDER))
    with_steps = people(4)
    for k, person in enumerate(with_steps):
        for episode in person.episodes:  # every participant states lane 3 and 25 m/s, speed first
            lane = {"ours": 3, "uncertainty": 2, "random": 1}[episode.condition]
            episode.steps = [RewardFeatures(0.0, lane, 25.0 - k, math.inf, 0.0, 0.0, 1.0)] * 2
    metrics = participant_metrics(load_study(build_database(tmp_path / "steps.sqlite3", with_steps)))
    table = build_table1(metrics, ORDER)
    assert to_markdown(table).splitlines()[0].endswith("| Crash rate | Return (stated) |")
    means = table.summary[table.summary["metric"] == "return_stated"].set_index("condition")["mean"]
    assert means["ours"] > means["uncertainty"] > means["random"]


def test_report_writes_every_file_and_regenerates_byte_for_byte(url, tmp_path):
    first = write_report(url, tmp_path / "a")
    write_report(url, tmp_path / "b")
    names = sorted(p.name for p in first.files)
    assert names == sorted(
        [
            "table1.md",
            "table1.tex",
            "table1.csv",
            "tests.csv",
            "metrics.csv",
            "by_position.csv",
            "differences.csv",
            "differences.md",
            "metrics.png",
            "queries_over_time.png",
            "response_times.png",
            "report.html",
        ]
    )
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert "Ours" in (tmp_path / "a" / "table1.md").read_text()
    differences = pd.read_csv(tmp_path / "a" / "differences.csv")
    assert set(differences["baseline"]) == {"uncertainty", "random"} and set(differences["condition"]) == {"ours"}
    repetitive = differences.set_index(["metric", "baseline"]).loc[("repetitive", "uncertainty")]
    assert repetitive["difference"] == pytest.approx(-np.mean([3, 4] * 4))  # Ours repeats nothing
    assert "Ours - Uncertainty" in (tmp_path / "a" / "differences.md").read_text()
    assert "ab" * 32 in (tmp_path / "a" / "report.html").read_text()


def test_synthetic_participants_are_marked_and_can_be_left_out(tmp_path):
    mixed = people(4)
    mixed[0].synthetic = mixed[1].synthetic = True
    url = build_database(tmp_path / "mixed.sqlite3", mixed)
    metrics = participant_metrics(load_study(url))
    assert set(metrics.loc[metrics["synthetic"], "participant"]) == {"p0", "p1"}
    write_report(url, tmp_path / "all")
    assert (tmp_path / "all" / "table1.md").read_text().startswith("SYNTHETIC DATA: 2 of 4 participants")
    assert "SYNTHETIC DATA" in (tmp_path / "all" / "report.html").read_text()
    real = write_report(url, tmp_path / "real", real_only=True)
    assert not (tmp_path / "real" / "table1.md").read_text().startswith("SYNTHETIC")
    assert set(real.table.summary["n"]) <= {2}


def test_pilot_participants_are_left_out_of_the_report_unless_included(tmp_path):
    study = people(4)
    study[3].pilot = True
    url = build_database(tmp_path / "pilot.sqlite3", study)
    runner = CliRunner()
    default = runner.invoke(app, ["report", "--db", url, "--out", str(tmp_path / "default")])
    assert default.exit_code == 0, default.output
    assert "1 pilot participant(s) left out" in default.output
    metrics = pd.read_csv(tmp_path / "default" / "metrics.csv")
    assert set(metrics["participant"]) == {"p0", "p1", "p2"}
    assert "p3" not in (tmp_path / "default" / "by_position.csv").read_text()
    kept = runner.invoke(app, ["report", "--db", url, "--out", str(tmp_path / "kept"), "--include-pilots"])
    assert kept.exit_code == 0, kept.output
    assert (tmp_path / "kept" / "table1.md").read_text().startswith("PILOT DATA: 1 of 4 participants are pilots")
    assert set(pd.read_csv(tmp_path / "kept" / "metrics.csv")["participant"]) == {"p0", "p1", "p2", "p3"}
    assert set(pd.read_csv(tmp_path / "kept" / "table1.csv")["n"]) == {4}
    assert set(pd.read_csv(tmp_path / "default" / "table1.csv")["n"]) == {3}


def test_the_report_shows_measures_by_drive_position_and_whether_scenarios_varied(url, tmp_path):
    write_report(url, tmp_path / "fixed")
    positions = pd.read_csv(tmp_path / "fixed" / "by_position.csv")
    expected = by_position(episode_metrics(load_study(url)))
    pd.testing.assert_frame_equal(positions, expected, check_exact=False, atol=1e-6)
    queries = positions[(positions.metric == "queries")].set_index("condition")
    assert queries.loc["uncertainty", "mean"] == pytest.approx(4.5) and queries.loc["uncertainty", "n"] == 8
    page = (tmp_path / "fixed" / "report.html").read_text()
    assert "Measures by drive position in the block" in page
    assert "drive position and scenario are the same thing" in page
    assert "<td>4.50 ± 0.19</td>" in page  # Uncertainty's questions at drive 1: 4 or 5, SE sqrt(2/7) / sqrt(8)

    varied = people(4)
    for k, person in enumerate(varied):  # Ours drives two scenarios, half the participants in each order
        ours = person.episodes[0]
        first, second = (1, 0) if k % 2 == 0 else (0, 1)
        person.episodes[0] = dataclasses.replace(ours, scenario_index=first, seed=20 + first)
        later = EpisodeSpec("ours", 0, 1, frames=ours.frames, scenario_index=second, seed=20 + second)
        person.episodes.insert(1, later)
    write_report(build_database(tmp_path / "varied.sqlite3", varied), tmp_path / "varied")
    page = (tmp_path / "varied" / "report.html").read_text()
    assert "The scenario order varied across participants" in page
    assert "Drives per scenario and position" in page
    positions = pd.read_csv(tmp_path / "varied" / "by_position.csv")
    ours = positions[(positions.condition == "ours") & (positions.metric == "queries")].set_index("position")
    assert ours["mean"].to_dict() == {1: 1.0, 2: 0.0} and ours["n"].to_dict() == {1: 4, 2: 4}
