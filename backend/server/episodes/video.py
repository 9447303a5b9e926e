"""A replayed drive as an MP4 file: the participant's frames above a caption band that marks the queries.

The frames are the ones streamed live, decoded from their lossless PNG and left untouched; everything the
researcher reads (time, the robot's action, each query's two options as the participant read them, the
answer and its response time) is drawn in a band below them. Queries pause a live drive until answered,
so the video holds the picture at each query for ``query_hold_s`` with the query in the band.

Frames, in order: the first picture (one frame), then for each decision step the holds of the queries asked
before it and its 15 live frames, the holds of a query still open at the end, and one frame saying how the
drive ended (when it has).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from backend.envs.frames import decode
from backend.server.episodes.replay import Replay, StoredQuery
from backend.server.episodes.spec import STEP_FRAMES
from backend.server.ws.messages import ACTION_LABELS, ACTION_NAMES

FPS = 15.0
"""Frames per second of the video: the live stream's rate (one frame per simulation sub-step)."""
BAND_PX = 64
LINE_PX = 18
FONT = cv2.FONT_HERSHEY_SIMPLEX
FONT_SCALE = 0.42
TEXT_BGR = (235, 235, 235)
QUERY_BGR = (40, 40, 200)
BAND_BGR = (32, 32, 32)


class VideoError(RuntimeError):
    """OpenCV could not write the video file."""


@dataclass(frozen=True)
class VideoSummary:
    """What was written."""

    path: Path
    frames: int
    width: int
    height: int
    queries: int


def label(action: int) -> str:
    """An action as the participant read it on the query's option."""
    return ACTION_LABELS[ACTION_NAMES[action]]


def query_lines(query: StoredQuery) -> list[str]:
    """The band's lines while ``query`` is on screen."""
    lines = [
        f"QUESTION q{query.step}-{query.sub} at t = {query.t_s:.1f} s",
        f"left: {label(query.left_action)}  |  right: {label(query.right_action)}",
    ]
    if query.status == "answered" and query.chosen_action is not None:
        rt = f"{query.response_time_ms / 1000:.2f} s" if query.response_time_ms is not None else "unknown time"
        lines.append(f"answer: {query.chosen_side} ({label(query.chosen_action)}) after {rt}")
    elif query.status == "timed_out":
        lines.append("answer: none (timed out; the car acted on what it believed)")
    else:
        lines.append("answer: not given yet (the drive stopped here)")
    return lines


def _banded(frame_rgb: np.ndarray, lines: list[str], marked: bool) -> np.ndarray:
    height, width = frame_rgb.shape[:2]
    out = np.empty((height + BAND_PX, width, 3), dtype=np.uint8)
    out[:height] = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR)
    out[height:] = QUERY_BGR if marked else BAND_BGR
    for k, line in enumerate(lines):
        origin = (6, height + LINE_PX * (k + 1) - 2)
        cv2.putText(out, line, origin, FONT, FONT_SCALE, TEXT_BGR, 1, cv2.LINE_AA)
    return out


def write_video(replay: Replay, out: Path, query_hold_s: float = 2.0) -> VideoSummary:
    """Write ``replay`` to ``out`` (MP4, MPEG-4 Part 2) and return what was written."""
    if query_hold_s <= 0:
        raise ValueError("query_hold_s must be positive")
    hold = max(1, round(query_hold_s * FPS))
    first = decode(replay.still)
    height, width = first.shape[:2]
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter.fourcc(*"mp4v"), FPS, (width, height + BAND_PX))
    if not writer.isOpened():
        raise VideoError(f"OpenCV cannot write an MP4 file at {out}")
    written = 0
    picture = first
    pending = sorted(replay.episode.queries, key=lambda q: (q.step, q.sub))

    def emit(frame: np.ndarray, lines: list[str], marked: bool = False) -> None:
        nonlocal written
        writer.write(_banded(frame, lines, marked))
        written += 1

    def holds(before_step: int | None) -> None:
        while pending and (before_step is None or pending[0].step <= before_step):
            lines = query_lines(pending.pop(0))
            for _ in range(hold):
                emit(picture, lines, marked=True)

    try:
        emit(first, [f"episode {replay.episode.public_id} ({replay.episode.study_slug})", "t = 0.0 s"])
        for step in replay.steps:
            holds(step.step)
            action = f"step {step.step}: {label(step.action)}"
            for index, image in enumerate(step.frames):
                picture = decode(image)
                emit(picture, [action, f"t = {step.rows[index].t_s:.2f} s"])
            if len(step.frames) != STEP_FRAMES:
                raise VideoError(f"step {step.step} has {len(step.frames)} frames, not {STEP_FRAMES}")
        holds(None)
        if replay.end.ended is not None:
            emit(picture, [f"end: {replay.end.ended}", f"t = {replay.end.t_s:.2f} s"])
    finally:
        writer.release()
    return VideoSummary(out, written, width, height + BAND_PX, len(replay.episode.queries))
