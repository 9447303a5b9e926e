"""Off-screen frames of the driving world and their encoding for streaming.

highway-env draws with pygame; off screen that needs ``SDL_VIDEODRIVER=offscreen`` (under ``dummy`` every frame
comes out black). The env captures the frames of all 15 sub-steps of a policy step
(:attr:`~backend.envs.highway.InterjectHighwayEnv.frames`); :class:`FrameEncoder` turns each into bytes for a
binary WebSocket message. JPEG is the default codec: measured on the paper's 600 x 150 view (see
docs/driving.md and ``make bench BENCH=road``) it is both the smallest and the fastest to encode of the
codecs OpenCV ships that every browser decodes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from backend.envs.errors import EnvError

Codec = Literal["jpeg", "webp", "png"]

#: file extension and MIME type of each codec, as a browser wants them
MIME_TYPES: dict[str, str] = {"jpeg": "image/jpeg", "webp": "image/webp", "png": "image/png"}


def ensure_offscreen_video() -> None:
    """Make pygame render off screen unless the process already chose a video driver.

    This is a process-level switch read by SDL itself when pygame first opens a display, so it has to be set
    here, before the env creates its viewer.
    """
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")


@dataclass(frozen=True)
class FrameEncoder:
    """Encodes RGB frames (H x W x 3, uint8) into one image file each.

    :param codec: ``jpeg`` (default), ``webp`` or ``png``.
    :param quality: 1..100 for jpeg and webp (ignored for png, which is lossless at compression level 1).
    """

    codec: Codec = "jpeg"
    quality: int = 80

    def __post_init__(self) -> None:
        if self.codec not in MIME_TYPES:
            raise EnvError(f"unknown codec {self.codec!r}; choose from {', '.join(MIME_TYPES)}")
        if not 1 <= self.quality <= 100:
            raise EnvError("quality must lie in 1..100")

    @property
    def mime_type(self) -> str:
        return MIME_TYPES[self.codec]

    def _params(self) -> list[int]:
        if self.codec == "jpeg":
            return [cv2.IMWRITE_JPEG_QUALITY, self.quality]
        if self.codec == "webp":
            return [cv2.IMWRITE_WEBP_QUALITY, self.quality]
        return [cv2.IMWRITE_PNG_COMPRESSION, 1]

    def encode(self, frame: np.ndarray) -> bytes:
        """One RGB frame as the bytes of an image file."""
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise EnvError(f"a frame is an H x W x 3 uint8 array, got {frame.shape} {frame.dtype}")
        bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
        ok, buffer = cv2.imencode("." + ("jpg" if self.codec == "jpeg" else self.codec), bgr, self._params())
        if not ok:
            raise EnvError(f"OpenCV could not encode a frame as {self.codec}")
        return buffer.tobytes()

    def encode_all(self, frames: list[np.ndarray]) -> list[bytes]:
        """Every frame of a policy step, in order."""
        return [self.encode(frame) for frame in frames]


def decode(data: bytes) -> np.ndarray:
    """An encoded frame back to an RGB array (for tests and for checking a stream)."""
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise EnvError("not an image OpenCV can decode")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
