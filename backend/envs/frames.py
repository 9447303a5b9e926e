"""Off-screen frames of the driving world and their encoding for streaming.

highway-env draws with pygame; off screen that needs ``SDL_VIDEODRIVER=offscreen`` (under ``dummy`` every frame
comes out black). The env captures the frames of all 15 sub-steps of a policy step
(:attr:`~backend.envs.highway.InterjectHighwayEnv.frames`); :class:`FrameEncoder` turns each into bytes for a
binary WebSocket message.

The codec was chosen by measurement on the paper's 600 x 150 view (docs/driving.md; ``make bench BENCH=road``
repeats it): the scene is flat colour, so lossless PNG with zlib level 3 and no row filter is about 2.3 kB a
frame in about 0.4 ms, four times smaller than JPEG at quality 80 (9 kB, 0.25 ms) and free of its ringing
around lane markings; WebP is as small but ten times slower to encode (4-6 ms). PNG is therefore the default,
and JPEG and WebP stay available.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np

from backend.envs.errors import EnvError

if TYPE_CHECKING:  # highway-env loads pygame and its env registry: only the checker needs the name
    from highway_env.envs.common.graphics import EnvViewer

Codec = Literal["jpeg", "webp", "png"]

#: file extension and MIME type of each codec, as a browser wants them
MIME_TYPES: dict[str, str] = {"jpeg": "image/jpeg", "webp": "image/webp", "png": "image/png"}


def ensure_offscreen_video() -> None:
    """Make pygame render off screen unless the process already chose a video driver.

    This is a process-level switch read by SDL itself when pygame first opens a display, so it has to be set
    here, before the env creates its viewer.
    """
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")


def grab_frame(viewer: EnvViewer) -> np.ndarray:
    """The viewer's current picture as a C-contiguous H x W x 3 RGB array.

    Equal to highway-env's ``EnvViewer.get_image()`` (same surface), but read row-major in one copy: the stock
    call returns a transposed view whose later copy (for encoding) costs more than drawing the frame.
    """
    import pygame  # imported late: highway-env, imported first, silences pygame's banner

    surface = viewer.screen if viewer.config["render_agent"] and not viewer.offscreen else viewer.sim_surface
    pixels = np.frombuffer(pygame.image.tobytes(surface, "RGB"), dtype=np.uint8)
    return pixels.reshape(surface.get_height(), surface.get_width(), 3)


@dataclass(frozen=True)
class FrameEncoder:
    """Encodes RGB frames (H x W x 3, uint8) into one image file each.

    :param codec: ``png`` (default, lossless), ``jpeg`` or ``webp``.
    :param quality: 1..100 for jpeg and webp; for png the zlib level, 0..9.
    """

    codec: Codec = "png"
    quality: int = 3

    def __post_init__(self) -> None:
        if self.codec not in MIME_TYPES:
            raise EnvError(f"unknown codec {self.codec!r}; choose from {', '.join(MIME_TYPES)}")
        allowed = range(0, 10) if self.codec == "png" else range(1, 101)
        if self.quality not in allowed:
            raise EnvError(f"quality of {self.codec} must lie in {allowed.start}..{allowed.stop - 1}")

    @property
    def mime_type(self) -> str:
        return MIME_TYPES[self.codec]

    def _params(self) -> list[int]:
        if self.codec == "jpeg":
            return [cv2.IMWRITE_JPEG_QUALITY, self.quality]
        if self.codec == "webp":
            return [cv2.IMWRITE_WEBP_QUALITY, self.quality]
        return [cv2.IMWRITE_PNG_COMPRESSION, self.quality, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]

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
