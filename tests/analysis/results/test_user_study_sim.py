"""The committed simulated user studies: their databases regenerate the committed reports byte for byte.

``user_study_sim/`` is the run of the protocol calibrated over whole blocks with imperfect teachers (equal
question budgets); ``user_study_sim/unequal_budgets/`` the earlier run of the per-drive calibration, kept for
comparison and as a database from before the scenario-order migration; ``user_study_sim/safety_filter/`` the
current run repeated with the robot's safety filter on (a trial: not recalibrated for it)."""

from __future__ import annotations

import lzma
import shutil
from pathlib import Path

import pytest

from analysis.data import load_study
from analysis.metrics import episode_metrics
from analysis.report import write_report
from backend.server.db.engine import Database
from backend.server.db.migrate import current_revision, head_revision, upgrade_database

RUN = Path(__file__).resolve().parents[3] / "analysis" / "results" / "user_study_sim"
UNEQUAL = RUN / "unequal_budgets"
SAFETY_FILTER = RUN / "safety_filter"
#: the paper's budget per drive
PAPER_BUDGET = 8.0
#: every method's mean questions per drive within this fraction of it (the fair-evidence issue's 15%)
BUDGET_TOLERANCE = 0.15


def decompressed(run: Path, tmp_path_factory: pytest.TempPathFactory) -> str:
    """A run's committed ``study.sqlite3.xz``, decompressed into a temporary folder, as a SQLAlchemy URL."""
    path = tmp_path_factory.mktemp(run.name) / "study.sqlite3"
    with lzma.open(run / "study.sqlite3.xz") as source, path.open("wb") as target:
        shutil.copyfileobj(source, target)
    return f"sqlite:///{path}"


@pytest.fixture(scope="module")
def database(tmp_path_factory: pytest.TempPathFactory) -> str:
    return decompressed(RUN, tmp_path_factory)


@pytest.fixture(scope="module")
def unequal_database(tmp_path_factory: pytest.TempPathFactory) -> str:
    return decompressed(UNEQUAL, tmp_path_factory)


def test_the_database_holds_22_completed_simulated_participants(database: str) -> None:
    data = load_study(database)
    people = data["participants"]
    assert data.slug == "paper-driving-study"
    assert len(people) == 22
    assert (people["status"] == "completed").all()
    assert people["is_synthetic"].astype(bool).all()
    protocol = (RUN.parents[2] / "study_protocols" / "paper_driving_study.yaml").read_text()
    assert data.protocol_text == protocol, "the run must use the committed protocol; rerun run.sh after changing it"


def test_every_method_asks_the_papers_budget(database: str) -> None:
    """Near-equal budgets: each condition's mean questions per drive within 15% of 8, and the drives in a
    balanced scenario order (every seed at every position of some block)."""
    drives = episode_metrics(load_study(database))
    queries = drives[drives["metric"] == "queries"]
    per_condition = queries.groupby("condition")["value"].mean()
    assert set(per_condition.index) == {"ours", "uncertainty", "random"}
    for condition, mean in per_condition.items():
        assert abs(mean - PAPER_BUDGET) <= BUDGET_TOLERANCE * PAPER_BUDGET, (condition, mean)
    assert queries.groupby("position")["seed"].nunique().eq(5).all()


@pytest.mark.parametrize(
    "run", [RUN, UNEQUAL, SAFETY_FILTER], ids=["equal_budgets", "unequal_budgets", "safety_filter"]
)
def test_the_report_regenerates_byte_for_byte(run: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    committed = run / "report"
    out = tmp_path_factory.mktemp("report")
    write_report(decompressed(run, tmp_path_factory), out)
    names = sorted(p.name for p in committed.iterdir())
    assert names == sorted(p.name for p in out.iterdir())
    for name in names:
        assert (out / name).read_bytes() == (committed / name).read_bytes(), name


def test_the_safety_filter_trial_is_the_main_runs_protocol_with_the_filter_and_crashes_nowhere(
    database: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """The trial compares with the run one folder up: the same protocol text but for the filter's one line."""
    trial = load_study(decompressed(SAFETY_FILTER, tmp_path_factory))
    lines = trial.protocol_text.splitlines(keepends=True)
    added = [line for line in lines if line.lstrip().startswith("safety_filter_steps:")]
    assert len(added) == 1 and added[0].split("#")[0].split(":")[1].strip() == "2"
    assert "".join(line for line in lines if line not in added) == load_study(database).protocol_text
    drives = episode_metrics(trial)
    assert len(trial["participants"]) == 22
    crashed = drives[drives["metric"] == "crash_rate"]["value"]
    assert len(crashed) == 22 * 15 and crashed.sum() == 0


def test_the_database_from_before_the_scenario_order_migrates_and_reads_as_fixed_order(
    unequal_database: str, tmp_path: Path
) -> None:
    """Its blocks drove seeds 1..5 in the listed order: read as it is, the analysis derives each drive's
    scenario from its position; migrated, the database stores the same (and the same measures come out)."""
    database = unequal_database
    before = load_study(database)
    episodes = before["episodes"]
    assert (episodes["scenario_index"] == episodes["episode_index"]).all()
    assert (before["participants"]["scenario_order_index"] == 0).all()
    copy = tmp_path / "migrated.sqlite3"
    shutil.copyfile(database.removeprefix("sqlite:///"), copy)
    migrated = Database(f"sqlite:///{copy}")
    try:
        assert current_revision(migrated.engine) == "0006"
        upgrade_database(migrated.engine)
        assert current_revision(migrated.engine) == head_revision()
    finally:
        migrated.dispose()
    after = load_study(f"sqlite:///{copy}")
    assert after["episodes"]["scenario_index"].tolist() == episodes["scenario_index"].tolist()
    drives = episode_metrics(before)
    assert drives.equals(episode_metrics(after))
    assert (drives["seed"] == drives["position"]).all()  # seeds 1..5 at positions 1..5: the confound
