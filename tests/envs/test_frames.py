"""Frame capture of every sub-step, off screen, and the streaming codecs."""

from __future__ import annotations

import numpy as np
import pytest

from backend.envs.errors import EnvError
from backend.envs.frames import FrameEncoder, decode
from backend.envs.highway import FASTER, IDLE, InterjectHighwayEnv


@pytest.fixture(scope="module")
def captured() -> tuple[InterjectHighwayEnv, list[np.ndarray]]:
    env = InterjectHighwayEnv(render_mode="rgb_array", capture_frames=True)
    env.reset(seed=3)
    env.step(FASTER)
    return env, list(env.frames)


def test_every_sub_step_has_a_frame_of_the_configured_size(captured) -> None:
    _, frames = captured
    assert len(frames) == 15
    assert all(frame.shape == (150, 600, 3) and frame.dtype == np.uint8 for frame in frames)
    assert all(frame.flags["C_CONTIGUOUS"] for frame in frames)


def test_frames_show_the_scene_not_a_black_screen(captured) -> None:
    _, frames = captured
    for frame in frames:
        assert frame.mean() > 50  # the grey road, not the black of the dummy video driver
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # road, markings, cars
    assert not np.array_equal(frames[0], frames[-1])  # the traffic moved during the step


def test_last_frame_equals_highway_envs_render(captured) -> None:
    env, frames = captured
    np.testing.assert_array_equal(frames[-1], env.render())


def test_no_frames_without_capture_or_render_mode() -> None:
    env = InterjectHighwayEnv()
    env.reset(seed=3)
    env.step(IDLE)
    assert env.frames == [] and len(env.substeps) == 15
    with pytest.raises(EnvError):
        env.capture_frame()


def test_png_is_lossless(captured) -> None:
    _, frames = captured
    encoder = FrameEncoder()
    assert encoder.codec == "png" and encoder.mime_type == "image/png"
    data = encoder.encode_all(frames[:3])
    for frame, blob in zip(frames[:3], data, strict=True):
        assert blob[:8] == b"\x89PNG\r\n\x1a\n"
        np.testing.assert_array_equal(decode(blob), frame)
        assert len(blob) < frame.nbytes / 20


@pytest.mark.parametrize(("codec", "magic"), [("jpeg", b"\xff\xd8"), ("webp", b"RIFF")])
def test_lossy_codecs_decode_close_to_the_frame(captured, codec: str, magic: bytes) -> None:
    _, frames = captured
    blob = FrameEncoder(codec, 80).encode(frames[0])
    assert blob.startswith(magic)
    error = np.abs(decode(blob).astype(int) - frames[0].astype(int)).mean()
    assert error < 4.0


@pytest.mark.parametrize(("codec", "quality"), [("gif", 80), ("png", 10), ("jpeg", 0)])
def test_bad_encoder_settings_are_rejected(codec: str, quality: int) -> None:
    with pytest.raises(EnvError):
        FrameEncoder(codec, quality)


def test_bad_frames_are_rejected() -> None:
    with pytest.raises(EnvError):
        FrameEncoder().encode(np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(EnvError):
        decode(b"not an image")
