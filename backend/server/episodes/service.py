"""What the server process holds for its episodes: the worker pool, the model it runs, and who runs what."""

from __future__ import annotations

import asyncio
import os
import socket
import uuid
from typing import Protocol

from backend.server.episodes.replays import ReplayPool
from backend.server.episodes.watch import WatchHubs
from backend.server.episodes.workers import WorkerPool
from backend.server.settings import Settings
from backend.server.ws.messages import CloseCode, CloseReason, close_reason
from models.driving.artifact import load_task_prior, read_manifest


class RunningEpisode(Protocol):
    """What the service needs of a connection that runs an episode: a way to end it (the runner is one)."""

    async def stop(self, code: CloseCode, reason: str) -> None:
        """Close the connection and return once its lease is released."""
        ...


class EpisodeService:
    """Started with the app (lifespan): checks the driving model, spawns the workers.

    ``owner`` names this process in episode leases (host, pid and a random part, so a restarted process with
    a recycled pid is still someone else). The service also knows which connection runs each episode in this
    process, so a second connection to the same episode (a refresh) takes it over: :meth:`take_over` and
    :meth:`release` are the only ways in and out of that table.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.owner = f"{socket.gethostname()[:30]}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.pool: WorkerPool | None = None
        self.model_sha256: str | None = None
        self.task_prior: str | None = None
        self._running: dict[int, RunningEpisode] = {}
        self._lock = asyncio.Lock()
        self.watchers = WatchHubs()
        """Researchers watching this process's running drives (read-only fan-out)."""
        self.replays = ReplayPool(settings.model_dir, settings.replay_concurrency, settings.fast_road)
        """Re-simulations of stored drives for the dashboard, in their own processes."""

    def start(self) -> None:
        """Read the model's manifest (a missing or corrupt artifact stops the server) and start the workers."""
        manifest = read_manifest(self.settings.model_dir)
        self.model_sha256 = manifest["sha256"]
        self.task_prior = load_task_prior(self.settings.model_dir).name
        self.pool = WorkerPool(self.settings.model_dir, self.settings.episode_workers)
        self.pool.start()

    def is_started(self) -> bool:
        """Whether the workers run (between :meth:`start` and :meth:`stop`)."""
        return self.pool is not None

    def started(self) -> tuple[WorkerPool, str, str]:
        """The workers, the model's sha256 and its task prior, once :meth:`start` has run."""
        if self.pool is None or self.model_sha256 is None or self.task_prior is None:
            raise RuntimeError("the episode service has not started")
        return self.pool, self.model_sha256, self.task_prior

    def stop(self) -> None:
        self.replays.stop()
        if self.pool is not None:
            self.pool.stop()
            self.pool = None

    async def take_over(self, episode_id: int, runner: RunningEpisode) -> None:
        """Make ``runner`` the one running the episode here, after stopping (and awaiting) the one before.

        The earlier connection is closed as taken over, and only once it has released the episode's lease
        does the new one go on to claim it; the lock keeps two take-overs of one episode from interleaving.
        """
        async with self._lock:
            previous = self._running.get(episode_id)
            if previous is not None:
                await previous.stop(
                    CloseCode.CONFLICT,
                    close_reason(CloseReason.EPISODE_TAKEN_OVER, "the drive was opened in another window"),
                )
            self._running[episode_id] = runner

    def release(self, episode_id: int, runner: RunningEpisode) -> None:
        """Forget ``runner`` for the episode, unless another connection has taken it over since."""
        if self._running.get(episode_id) is runner:
            del self._running[episode_id]

    def running(self, episode_id: int) -> RunningEpisode | None:
        """The connection that runs the episode in this process, if one does."""
        return self._running.get(episode_id)
