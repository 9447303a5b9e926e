"""Replay: a drive streamed by a real server is re-simulated from the database alone, frame for frame;
``interject replay`` writes it as an MP4 that OpenCV reads back; the dashboard's replay route sends the
participant's frame messages byte for byte, with the queries' timeline."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest
from typer.testing import CliRunner

from backend.cli import app
from backend.envs.frames import decode
from backend.server.db.engine import Database
from backend.server.episodes.replay import load_episode, replay_episode
from backend.server.episodes.replays import MEDIA_TYPE, ReplayPool, unpack_frames
from backend.server.episodes.video import BAND_PX
from backend.server.errors import RateLimitedError
from backend.server.ws.messages import FrameHeader, FrameKind
from tests.devmodel import export_development_network
from tests.protocols import small_protocol
from tests.server.conftest import ADMIN_TOKEN
from tests.server.live import LiveServer
from tests.server.stream_client import Drive, drive
from tests.server.ws.test_stream import _enter, _frame_rows, _server

pytestmark = pytest.mark.slow

STUDY = small_protocol(
    "replay",
    ["{id: cond_alpha, method: random, p: 0.6}"],
    "{per_condition: 1, duration_s: 3, seeds: [6], countdown_s: 0}",
    "hypotheses: {count: 20, seed: 2}\n",
)


@pytest.fixture(scope="module")
def driven(tmp_path_factory: pytest.TempPathFactory, dev_model_dir: Path) -> Iterator[tuple[LiveServer, str, Drive]]:
    """One participant's drive, streamed live and stored by a real server (SQLite): (server, episode, stream)."""
    tmp_path = tmp_path_factory.mktemp("replay")
    server = _server(tmp_path, f"sqlite:///{tmp_path / 'study.sqlite3'}", dev_model_dir, STUDY)
    server.start()
    try:
        token, page = _enter(server, "replay")
        streamed = drive(server.ws_url, page["episode_id"], token)
        assert streamed.end is not None and streamed.answers, "the drive must end and ask at least once"
        yield server, page["episode_id"], streamed
    finally:
        server.stop()


def _frames(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


def test_a_replayed_drive_is_the_stored_drive_and_the_streamed_frames(driven, dev_model_dir: Path):
    server, episode_id, streamed = driven
    database = Database(server.database_url)
    try:
        stored = load_episode(database, "replay", episode_id)
    finally:
        database.dispose()
    replay = replay_episode(stored, dev_model_dir)
    assert replay.rows == _frame_rows(server, episode_id) == stored.ego_frames
    assert len(replay.rows) == 45  # 3 s at 15 Hz
    replay.check_stored_frames()
    assert replay.still == streamed.still
    assert [image for step in replay.steps for image in step.frames] == streamed.live_images
    answered = [(f"q{q.step}-{q.sub}", q.chosen_side) for q in stored.queries]
    assert answered == [(answer["query_id"], answer["side"]) for answer in streamed.answers]


def test_interject_replay_writes_the_drive_with_its_queries_as_an_mp4(driven, dev_model_dir: Path, tmp_path: Path):
    server, episode_id, streamed = driven
    out = tmp_path / "drive.mp4"
    args = ["replay", "--db", server.database_url, "--study", "replay", "--episode", episode_id, "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--model-dir", str(dev_model_dir), "--query-hold-s", "1"])
    assert result.exit_code == 0, result.output
    frames = _frames(out)
    queries = len(streamed.answers)
    assert len(frames) == 1 + 3 * 15 + queries * 15 + 1  # first picture, live frames, query holds, the end
    assert frames[0].shape == (150 + BAND_PX, 600, 3)
    still = cv2.cvtColor(decode(streamed.still), cv2.COLOR_RGB2BGR)
    assert np.abs(frames[0][:150].astype(int) - still).mean() < 4  # the picture itself, up to the codec
    assert f"{queries} queries" in result.output


def test_interject_replay_refuses_an_unknown_episode_and_another_model(driven, tmp_path: Path):
    server, episode_id, _ = driven
    base = ["replay", "--db", server.database_url, "--study", "replay", "--out", str(tmp_path / "x.mp4")]
    other = export_development_network(tmp_path / "other-model", seed=1)
    unknown = CliRunner().invoke(app, [*base, "--episode", "nope", "--model-dir", str(other)])
    assert unknown.exit_code == 2 and "has no episode 'nope'" in unknown.output
    wrong = CliRunner().invoke(app, [*base, "--episode", episode_id, "--model-dir", str(other)])
    assert wrong.exit_code == 2 and "was driven with model" in wrong.output
    assert not (tmp_path / "x.mp4").exists()


def _admin(server: LiveServer) -> httpx.Client:
    return httpx.Client(base_url=server.url, timeout=120, headers={"Authorization": f"Bearer {ADMIN_TOKEN}"})


def test_the_dashboard_replay_sends_the_very_frames_the_participant_was_streamed(driven):
    """Byte for byte: the replay route's body holds the still and every live frame message as the live
    socket sent them (PNG is deterministic here: same picture, same encoder, same bytes)."""
    server, episode_id, streamed = driven
    with _admin(server) as client:
        response = client.get(f"/api/v1/admin/studies/replay/episodes/{episode_id}/replay")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == MEDIA_TYPE
    messages = [FrameHeader.unpack(message) for message in unpack_frames(response.content)]
    (still_header, still), *live = messages
    assert still_header.kind is FrameKind.STILL and still == streamed.still
    assert all(header.kind is FrameKind.LIVE for header, _ in live)
    assert [(header.step, header.index) for header, _ in live] == streamed.live_frames
    assert [image for _, image in live] == streamed.live_images


def test_the_dashboard_timeline_lists_every_query_with_both_options_the_answer_and_its_time(driven):
    server, episode_id, streamed = driven
    with _admin(server) as client:
        listed = client.get("/api/v1/admin/studies/replay/episodes").json()
        timeline = client.get(f"/api/v1/admin/studies/replay/episodes/{episode_id}/timeline").json()
    (episode,) = [row for row in listed if row["episode_id"] == episode_id]
    assert episode["status"] == "completed" and episode["running_on"] is None
    assert episode["questions"] == episode["answered"] == len(streamed.answers)
    assert timeline["frames_stored"] == len(streamed.live_images) == 15 * len(timeline["steps"])
    sent = [(a["query_id"], a["left"], a["right"], a["side"]) for a in streamed.answers]
    shown = [(q["query_id"], q["left"]["action"], q["right"]["action"], q["chosen_side"]) for q in timeline["queries"]]
    assert shown == sent
    database = Database(server.database_url)
    try:
        stored = load_episode(database, "replay", episode_id)
    finally:
        database.dispose()
    assert [q["response_time_ms"] for q in timeline["queries"]] == [q.response_time_ms for q in stored.queries]
    assert all(q["status"] == "answered" and q["response_time_ms"] is not None for q in timeline["queries"])
    assert all(q["left"]["label"] and q["right"]["label"] for q in timeline["queries"])


def test_replay_and_timeline_need_the_admin_token(driven):
    server, episode_id, _ = driven
    token, _ = _enter(server, "replay")  # a participant of the same study
    for path in ("replay", "timeline"):
        url = f"{server.url}/api/v1/admin/studies/replay/episodes/{episode_id}/{path}"
        assert httpx.get(url, timeout=30).status_code == 401
        assert httpx.get(url, headers={"Authorization": f"Bearer {token}"}, timeout=30).status_code == 401
    with _admin(server) as client:
        missing = client.get("/api/v1/admin/studies/replay/episodes/" + "0" * 24 + "/replay")
    assert missing.status_code == 404 and missing.json()["error"] == "unknown_episode"


def test_one_replay_too_many_is_refused_at_once(driven, dev_model_dir: Path):
    """With room for one replay, a second one asked meanwhile gets 429 replays_busy; the first completes."""
    server, episode_id, streamed = driven
    pool = ReplayPool(dev_model_dir, size=1)
    database = Database(server.database_url)

    async def both() -> list:
        return await asyncio.gather(
            pool.replay(database, "replay", episode_id),
            pool.replay(database, "replay", episode_id),
            return_exceptions=True,
        )

    try:
        first, second = asyncio.run(both())
    finally:
        pool.stop()
        database.dispose()
    assert isinstance(second, RateLimitedError) and second.code == "replays_busy"
    assert not isinstance(first, BaseException) and first.still == streamed.still
