"""Stream pacing: people always drive in real time; only simulated participants may be sped up."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from backend.server.episodes.runner import FRAME_RATE_HZ, stream_frame_rate_hz
from backend.server.episodes.store import EpisodeAccess
from backend.server.settings import Settings


def _frame_rate(tmp_path: Path, speed: float, synthetic: bool) -> float:
    settings = Settings(var_dir=tmp_path, synthetic_stream_speed=speed)
    access = EpisodeAccess(1, "e1", 1, "p1", None, False, 4.0, 0.0, None, is_synthetic=synthetic)  # type: ignore[arg-type]
    return stream_frame_rate_hz(settings, access)


def test_people_stream_in_real_time_whatever_the_synthetic_speed(tmp_path: Path):
    assert _frame_rate(tmp_path, 20.0, synthetic=False) == FRAME_RATE_HZ


def test_simulated_participants_stream_at_the_configured_multiple(tmp_path: Path):
    assert _frame_rate(tmp_path, 20.0, synthetic=True) == 20.0 * FRAME_RATE_HZ
    assert _frame_rate(tmp_path, 1.0, synthetic=True) == FRAME_RATE_HZ


@pytest.mark.parametrize("speed", [0.5, 0.0, 5000.0])
def test_out_of_range_speeds_are_refused(tmp_path: Path, speed: float):
    with pytest.raises(ValueError, match="synthetic_stream_speed"):
        Settings(var_dir=tmp_path, synthetic_stream_speed=speed)


def test_access_defaults_to_a_person():
    access = EpisodeAccess(1, "e1", 1, "p1", None, False, 4.0, 0.0, None)  # type: ignore[arg-type]
    assert access.is_synthetic is False
    assert replace(access, is_synthetic=True).is_synthetic
