"""Worker processes: the same episode as in this process; a dead worker fails its calls instead of hanging."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path

import pytest

from backend.server.episodes.workers import WorkerError, WorkerPool
from tests.devmodel import development_network
from tests.server.episodes.offline import run_offline
from tests.server.episodes.test_sim import spec

pytestmark = pytest.mark.slow


async def _drive_in_worker(pool: WorkerPool) -> list:
    handle, resume = await pool.open(dataclasses.replace(spec(), render=True), [])
    rows = list(resume.rows)
    assert resume.still is not None
    while True:
        decision = await handle.decide()
        if decision.kind == "query":
            assert decision.previews
            await handle.answer(min(decision.pair))
            continue
        out = await handle.execute(decision.action)
        assert len(out.frames) == 15
        rows += out.rows
        if out.ended:
            break
    await handle.close()
    return rows


def test_a_worker_runs_the_episode_the_offline_run_does(dev_model_dir: Path):
    pool = WorkerPool(dev_model_dir, size=1)
    pool.start()
    try:
        rows = asyncio.run(_drive_in_worker(pool))
    finally:
        pool.stop()
    _, _, expected = run_offline(spec(), development_network())
    assert rows == expected


def test_a_dead_worker_fails_pending_and_later_calls(dev_model_dir: Path):
    pool = WorkerPool(dev_model_dir, size=1)
    pool.start()

    async def scenario() -> None:
        handle, _ = await pool.open(spec(), [])
        handle.worker.process.kill()
        with pytest.raises(WorkerError):
            await asyncio.wait_for(handle.decide(), 30)
        with pytest.raises(WorkerError):
            await handle.decide()
        await handle.close()
        replacement, resume = await pool.open(spec(), [])  # a fresh worker takes new episodes
        assert resume.step == 0
        assert replacement.worker is not handle.worker
        await replacement.close()

    try:
        asyncio.run(scenario())
    finally:
        pool.stop()
