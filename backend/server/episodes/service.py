"""What the server process holds for its episodes: the worker pool, the model it runs, and who runs what."""

from __future__ import annotations

import asyncio
import os
import socket
import uuid
from typing import TYPE_CHECKING

from backend.server.episodes.workers import WorkerPool
from backend.server.settings import Settings
from models.driving.artifact import load_task_prior, read_manifest

if TYPE_CHECKING:
    from backend.server.episodes.runner import EpisodeRunner


class EpisodeService:
    """Started with the app (lifespan): checks the driving model, spawns the workers.

    ``owner`` names this process in episode leases (host, pid and a random part, so a restarted process with
    a recycled pid is still someone else). ``running`` maps an episode row id to the connection running it
    in this process, so a second connection to the same episode (a refresh) takes it over.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.owner = f"{socket.gethostname()[:30]}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.pool: WorkerPool | None = None
        self.model_sha256: str | None = None
        self.task_prior: str | None = None
        self.running: dict[int, EpisodeRunner] = {}
        self.lock = asyncio.Lock()

    def start(self) -> None:
        """Read the model's manifest (a missing or corrupt artifact stops the server) and start the workers."""
        manifest = read_manifest(self.settings.model_dir)
        self.model_sha256 = manifest["sha256"]
        self.task_prior = load_task_prior(self.settings.model_dir).name
        self.pool = WorkerPool(self.settings.model_dir, self.settings.episode_workers)
        self.pool.start()

    def started(self) -> tuple[WorkerPool, str, str]:
        """The workers, the model's sha256 and its task prior, once :meth:`start` has run."""
        if self.pool is None or self.model_sha256 is None or self.task_prior is None:
            raise RuntimeError("the episode service has not started")
        return self.pool, self.model_sha256, self.task_prior

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.stop()
            self.pool = None
