"""Read a study's data into pandas tables, from its database or from an export.

Sources:

- a SQLAlchemy URL (``sqlite:///var/interject.sqlite3``, ``postgresql://...``): the study's rows are selected
  through its participants, as the server's exports do;
- an export: the zip the researcher downloads (``/api/v1/admin/studies/{slug}/export.zip``) or the folder it
  unpacks to (``parquet/<table>.parquet``, else ``csv/<table>.csv``); an export made before a table existed
  (:data:`LATER_TABLES`) loads that table empty.

A database or export from before a column existed gets the column with the value it would have held
(:func:`with_later_columns`): the episodes of such a study were driven in the fixed scenario order, so each
drive's ``scenario_index`` is its position ``episode_index``, and every participant's scenario key is 0.

Pilot participants (the researcher's pilot links) are left out unless ``include_pilots`` asks for them: every
table loses their rows (through the participant or the episode), and the data says how many went
(:attr:`StudyData.pilots_left_out`). A source from before the flag existed has no pilots.

Either way every table comes back with the ``study_slug`` and ``protocol_sha256`` columns the exports stamp on
every row, so a number computed from it can always be traced to the exact protocol. The analysis talks to
the database only through SQL: it never imports the server.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import sqlalchemy as sa

TABLES = (
    "participants",
    "condition_assignments",
    "survey_answers",
    "episodes",
    "ego_frames",
    "step_features",
    "decisions",
    "queries",
)
STAMPS = ("study_slug", "protocol_sha256")
#: tables added after exports were first made, with their columns: an older export loads them empty
LATER_TABLES = {
    "step_features": (
        "episode_id",
        "step_index",
        "collision",
        "lane",
        "forward_speed_m_s",
        "gap_m",
        "lane_change",
        "acceleration_change",
        "on_road",
    ),
}


def with_later_columns(name: str, frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` (table ``name``) with the columns added after its source was made, as they would have been
    stored then (database revision 0007: every block drove its seeds in the listed order)."""
    if name == "episodes" and "scenario_index" not in frame:
        frame = frame.assign(scenario_index=frame["episode_index"])
    if name == "participants" and "scenario_order_index" not in frame:
        frame = frame.assign(scenario_order_index=0)
    if name == "participants" and "is_pilot" not in frame:  # revision 0009
        frame = frame.assign(is_pilot=False)
    return frame


class StudyDataError(ValueError):
    """The source does not hold the study asked for, or is not a study database or export."""


@dataclass(frozen=True)
class StudyData:
    """The raw tables of one study (one DataFrame per table, stamped) and its protocol text."""

    slug: str
    protocol_sha256: str
    protocol_text: str
    tables: dict[str, pd.DataFrame]
    pilots_left_out: int = 0
    """Pilot participants in the source whose rows these tables leave out."""

    def __getitem__(self, name: str) -> pd.DataFrame:
        return self.tables[name]


#: how each table reaches the study: the SQL that selects its rows for study id :sid
_SCOPED_SQL = {
    "participants": "SELECT t.* FROM participants t WHERE t.study_id = :sid",
    "condition_assignments": (
        "SELECT t.* FROM condition_assignments t JOIN participants p ON p.id = t.participant_id WHERE p.study_id = :sid"
    ),
    "survey_answers": (
        "SELECT t.* FROM survey_answers t JOIN participants p ON p.id = t.participant_id WHERE p.study_id = :sid"
    ),
    "episodes": "SELECT t.* FROM episodes t JOIN participants p ON p.id = t.participant_id WHERE p.study_id = :sid",
}
_VIA_EPISODE = (
    "SELECT t.* FROM {table} t JOIN episodes e ON e.id = t.episode_id "
    "JOIN participants p ON p.id = e.participant_id WHERE p.study_id = :sid"
)
_ORDER = {
    "participants": ["id"],
    "condition_assignments": ["id"],
    "survey_answers": ["id"],
    "episodes": ["id"],
    "ego_frames": ["episode_id", "frame_index"],
    "step_features": ["episode_id", "step_index"],
    "decisions": ["id"],
    "queries": ["id"],
}


def load_study(source: str | Path, slug: str | None = None, include_pilots: bool = False) -> StudyData:
    """Load one study from a database URL or an export (zip or folder); ``slug`` may be omitted when the
    source holds a single study. Pilot participants are left out unless ``include_pilots``."""
    data = _load(source, slug)
    return data if include_pilots else without_pilots(data)


def _load(source: str | Path, slug: str | None) -> StudyData:
    text = str(source)
    if "://" in text:
        return _from_database(text, slug)
    path = Path(source)
    if path.is_file() and zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as archive:
            return _from_export(lambda name: archive.read(name), set(archive.namelist()), slug)
    if path.is_dir():
        names = {p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()}
        return _from_export(lambda name: (path / name).read_bytes(), names, slug)
    raise StudyDataError(f"{source} is neither a database URL, an export zip nor an export folder")


def pilot_participants(data: StudyData) -> set[str]:
    """Public ids of the pilot participants still in ``data``."""
    participants = data["participants"]
    flagged = participants["is_pilot"].fillna(False).astype(bool)
    return set(participants.loc[flagged, "public_id"])


def without_pilots(data: StudyData) -> StudyData:
    """``data`` with every row of its pilot participants left out (rows reach them by participant or episode)."""
    participants = data["participants"]
    pilot = participants["is_pilot"].fillna(False).astype(bool)
    if not pilot.any():
        return data
    pilot_ids = set(participants.loc[pilot, "id"])
    pilot_episodes = set(data["episodes"].loc[data["episodes"]["participant_id"].isin(pilot_ids), "id"])
    tables = {}
    for name, frame in data.tables.items():
        if name == "participants":
            keep = ~frame["id"].isin(pilot_ids)
        elif "participant_id" in frame:
            keep = ~frame["participant_id"].isin(pilot_ids)
        else:
            keep = ~frame["episode_id"].isin(pilot_episodes)
        tables[name] = frame[keep].reset_index(drop=True)
    return StudyData(
        data.slug, data.protocol_sha256, data.protocol_text, tables, data.pilots_left_out + int(pilot.sum())
    )


def _from_database(url: str, slug: str | None) -> StudyData:
    engine = sa.create_engine(url)
    try:
        with engine.connect() as connection:
            studies = pd.read_sql(sa.text("SELECT id, slug, protocol_text, protocol_sha256 FROM studies"), connection)
            study = _pick_study(studies, slug)
            tables = {}
            for name in TABLES:
                sql = _SCOPED_SQL.get(name, _VIA_EPISODE.format(table=name))
                frame = pd.read_sql(sa.text(sql), connection, params={"sid": int(study["id"])})
                frame = with_later_columns(name, frame.sort_values(_ORDER[name], kind="stable").reset_index(drop=True))
                frame.insert(0, "protocol_sha256", study["protocol_sha256"])
                frame.insert(0, "study_slug", study["slug"])
                tables[name] = frame
    finally:
        engine.dispose()
    return StudyData(study["slug"], study["protocol_sha256"], study["protocol_text"], tables)


def _pick_study(studies: pd.DataFrame, slug: str | None) -> pd.Series:
    if slug is None:
        if len(studies) != 1:
            raise StudyDataError(f"the source holds {len(studies)} studies; name one with its slug")
        return studies.iloc[0]
    match = studies[studies["slug"] == slug]
    if match.empty:
        raise StudyDataError(f"no study {slug!r} in the source (it has {', '.join(studies['slug'])})")
    return match.iloc[0]


def _from_export(read, names: set[str], slug: str | None) -> StudyData:
    tables = {}
    for name in TABLES:
        if f"parquet/{name}.parquet" in names:
            frame = pd.read_parquet(io.BytesIO(read(f"parquet/{name}.parquet")))
        elif f"csv/{name}.csv" in names:
            frame = pd.read_csv(io.BytesIO(read(f"csv/{name}.csv")))
        elif name in LATER_TABLES:
            frame = pd.DataFrame(columns=[*STAMPS, *LATER_TABLES[name]])
        else:
            raise StudyDataError(f"the export has no table {name!r}")
        tables[name] = with_later_columns(name, frame.sort_values(_ORDER[name], kind="stable").reset_index(drop=True))
    stamps = tables["participants"][list(STAMPS)].drop_duplicates()
    if len(stamps) > 1:
        raise StudyDataError("the export mixes studies")
    if stamps.empty:
        raise StudyDataError("the export has no participants")
    found_slug, sha = stamps.iloc[0]
    if slug is not None and slug != found_slug:
        raise StudyDataError(f"the export holds study {found_slug!r}, not {slug!r}")
    protocol_text = read("protocol.yaml").decode() if "protocol.yaml" in names else ""
    return StudyData(found_slug, sha, protocol_text, tables)
