"""The committed simulated user study: its database regenerates the committed report byte for byte."""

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


@pytest.fixture(scope="module")
def database(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The committed ``study.sqlite3.xz``, decompressed into a temporary folder, as a SQLAlchemy URL."""
    path = tmp_path_factory.mktemp("user_study_sim") / "study.sqlite3"
    with lzma.open(RUN / "study.sqlite3.xz") as source, path.open("wb") as target:
        shutil.copyfileobj(source, target)
    return f"sqlite:///{path}"


def test_the_database_holds_22_completed_simulated_participants(database: str) -> None:
    data = load_study(database)
    people = data["participants"]
    assert data.slug == "paper-driving-study"
    assert len(people) == 22
    assert (people["status"] == "completed").all()
    assert people["is_synthetic"].astype(bool).all()
    protocol = (RUN.parents[2] / "study_protocols" / "paper_driving_study.yaml").read_text()
    assert data.protocol_text == protocol, "the run must use the committed protocol; rerun run.sh after changing it"


def test_the_report_regenerates_byte_for_byte(database: str, tmp_path: Path) -> None:
    committed = RUN / "report"
    write_report(database, tmp_path)
    names = sorted(p.name for p in committed.iterdir())
    assert names == sorted(p.name for p in tmp_path.iterdir())
    for name in names:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name


def test_the_database_from_before_the_scenario_order_migrates_and_reads_as_fixed_order(
    database: str, tmp_path: Path
) -> None:
    """Its blocks drove seeds 1..5 in the listed order: read as it is, the analysis derives each drive's
    scenario from its position; migrated, the database stores the same (and the same measures come out)."""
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
