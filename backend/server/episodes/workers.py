"""Simulation worker processes: they own the envs, so the event loop never steps physics.

Each worker is a spawned process holding any number of :class:`~backend.server.episodes.sim.EpisodeSim`s,
fed through one pipe: requests ``(request_id, op, key, args)``, replies ``(request_id, ok, value)``. A thread
per worker reads the replies and resolves the asyncio futures awaiting them, so the event loop only
shuttles messages. A new episode goes to the worker with the fewest open episodes. A worker that dies
fails its pending calls with :class:`WorkerError` (the runner closes the socket; the browser reconnects and
the episode is rebuilt by replay on a fresh worker).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import multiprocessing
import os
import threading
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from backend.server.episodes.spec import DecisionOut, EpisodeSpec, ResumeOut, StepOut, StoredDecision


class WorkerError(RuntimeError):
    """A worker failed a request, or died."""


def _serve(conn: Connection, model_dir: str) -> None:
    """The worker process: load the network once, then run requests until the pipe closes."""
    from backend.server.episodes.sim import EpisodeSim
    from models.driving.artifact import load_network, load_task_prior

    network, prior = load_network(Path(model_dir)), load_task_prior(Path(model_dir))
    sims: dict[int, EpisodeSim] = {}
    while True:
        try:
            request_id, op, key, args = conn.recv()
        except (EOFError, OSError):
            return
        if op == "exit":
            return
        try:
            if op == "open":
                spec, history = args
                sims[key] = EpisodeSim(spec, network, prior)
                value: Any = sims[key].replay(history)
            elif op == "close":
                value = sims.pop(key, None) is not None
            else:
                value = getattr(sims[key], op)(*args)
            reply = (request_id, True, value)
        except Exception as exc:  # every failure goes back to the caller, the worker stays up
            reply = (request_id, False, f"{type(exc).__name__}: {exc}")
        conn.send(reply)


@dataclass
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    pending: dict[int, tuple[asyncio.AbstractEventLoop, asyncio.Future]] = field(default_factory=dict)
    episodes: int = 0
    alive: bool = True


class WorkerPool:
    """``size`` worker processes (0: one per core) that load the Q-network from ``model_dir``."""

    def __init__(self, model_dir: Path, size: int = 0) -> None:
        self.model_dir = Path(model_dir)
        self.size = size or os.cpu_count() or 1
        self._context = multiprocessing.get_context("spawn")  # the server has threads: never fork it
        self._workers: list[_Worker] = []
        self._ids = itertools.count(1)
        self._keys = itertools.count(1)
        self._lock = threading.Lock()

    def start(self) -> None:
        with self._lock:
            while len(self._workers) < self.size:
                self._workers.append(self._spawn())

    def _spawn(self) -> _Worker:
        parent, child = self._context.Pipe()
        process = self._context.Process(
            target=_serve, args=(child, str(self.model_dir)), daemon=True, name="interject-sim"
        )
        process.start()
        child.close()
        worker = _Worker(process, parent)
        threading.Thread(target=self._read, args=(worker,), daemon=True, name="interject-sim-reader").start()
        return worker

    def _read(self, worker: _Worker) -> None:
        while True:
            try:
                request_id, ok, value = worker.conn.recv()
            except (EOFError, OSError):
                break
            loop, future = worker.pending.pop(request_id)
            loop.call_soon_threadsafe(_settle, future, ok, value)
        worker.alive = False
        for loop, future in list(worker.pending.values()):
            loop.call_soon_threadsafe(_settle, future, False, "the simulation worker stopped")
        worker.pending.clear()

    def _pick(self) -> _Worker:
        with self._lock:
            self._workers = [w for w in self._workers if w.alive] + [
                self._spawn() for w in self._workers if not w.alive
            ]
            worker = min(self._workers, key=lambda w: w.episodes)
            worker.episodes += 1
            return worker

    async def call(self, worker: _Worker, op: str, key: int, *args: Any) -> Any:
        loop = asyncio.get_running_loop()
        future = loop.create_future()
        request_id = next(self._ids)
        if not worker.alive:
            raise WorkerError("the simulation worker stopped")
        worker.pending[request_id] = (loop, future)
        try:
            with worker.send_lock:
                worker.conn.send((request_id, op, key, args))
        except OSError as exc:
            worker.pending.pop(request_id, None)
            raise WorkerError("the simulation worker stopped") from exc
        if not worker.alive:  # it died between the check and the send: nobody will answer
            _settle(future, False, "the simulation worker stopped")
        return await future

    async def open(self, spec: EpisodeSpec, history: list[StoredDecision]) -> tuple[SimHandle, ResumeOut]:
        """Build (and replay) an episode on the least busy worker."""
        worker = self._pick()
        handle = SimHandle(self, worker, next(self._keys))
        try:
            resume = await self.call(worker, "open", handle.key, spec, history)
        except BaseException:
            await handle.close()
            raise
        return handle, resume

    def stop(self) -> None:
        """Ask every worker to exit, wait briefly, then close the pipes.

        An explicit request, not just closing our end: the reader thread blocked on the pipe keeps it open,
        so the worker would never see the end of file. (If this process dies, the kernel closes it.)
        """
        with self._lock:
            workers, self._workers = self._workers, []
        for worker in workers:
            with contextlib.suppress(OSError), worker.send_lock:
                worker.conn.send((0, "exit", 0, ()))
        for worker in workers:
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(timeout=5)
            worker.conn.close()


def _settle(future: asyncio.Future, ok: bool, value: Any) -> None:
    if future.done():
        return
    if ok:
        future.set_result(value)
    else:
        future.set_exception(WorkerError(value))


@dataclass
class SimHandle:
    """One episode on one worker: the asyncio face of :class:`~backend.server.episodes.sim.EpisodeSim`."""

    pool: WorkerPool
    worker: _Worker
    key: int
    closed: bool = False

    async def decide(self) -> DecisionOut:
        return await self.pool.call(self.worker, "decide", self.key)

    async def answer(self, chosen_action: int) -> None:
        await self.pool.call(self.worker, "answer", self.key, chosen_action)

    async def timeout(self) -> DecisionOut:
        return await self.pool.call(self.worker, "timeout", self.key)

    async def execute(self, action: int) -> StepOut:
        return await self.pool.call(self.worker, "execute", self.key, action)

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.worker.episodes -= 1
        if self.worker.alive:
            with contextlib.suppress(WorkerError, OSError):
                await self.pool.call(self.worker, "close", self.key)
