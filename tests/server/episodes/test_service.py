"""Who runs which episode in this process: a take-over stops the earlier connection; a stale release is ignored."""

from __future__ import annotations

import asyncio

from backend.server.episodes.service import EpisodeService
from backend.server.settings import Settings
from backend.server.ws.messages import CloseCode, CloseReason


class _Runner:
    """Records how it was stopped; releases only after a turn of the event loop, as a real runner would."""

    def __init__(self) -> None:
        self.stopped: list[tuple[CloseCode, str]] = []

    async def stop(self, code: CloseCode, reason: str) -> None:
        await asyncio.sleep(0)
        self.stopped.append((code, reason))


def _service(tmp_path) -> EpisodeService:
    return EpisodeService(Settings(var_dir=tmp_path))


def test_a_second_connection_takes_the_episode_over(tmp_path):
    service = _service(tmp_path)
    first, second = _Runner(), _Runner()

    async def scenario() -> None:
        await service.take_over(7, first)
        assert service.running(7) is first and not first.stopped
        await service.take_over(7, second)

    asyncio.run(scenario())
    assert service.running(7) is second
    assert [code for code, _ in first.stopped] == [CloseCode.CONFLICT]
    assert first.stopped[0][1].startswith(CloseReason.EPISODE_TAKEN_OVER.value)
    assert not second.stopped


def test_the_earlier_connection_ending_late_does_not_release_the_new_one(tmp_path):
    service = _service(tmp_path)
    first, second = _Runner(), _Runner()

    async def scenario() -> None:
        await service.take_over(7, first)
        await service.take_over(7, second)

    asyncio.run(scenario())
    service.release(7, first)  # the old runner's finally comes after the take-over
    assert service.running(7) is second
    service.release(7, second)
    assert service.running(7) is None


def test_episodes_are_kept_apart(tmp_path):
    service = _service(tmp_path)
    one, other = _Runner(), _Runner()

    async def scenario() -> None:
        await service.take_over(1, one)
        await service.take_over(2, other)

    asyncio.run(scenario())
    assert service.running(1) is one and service.running(2) is other
    assert not one.stopped and not other.stopped


def test_a_service_is_not_started_until_it_starts(tmp_path):
    assert not _service(tmp_path).is_started()
