"""``interject bots``: N simulated participants, K at a time, through the real HTTP and WebSocket interface.

The run first gets one synthetic one-time link per bot with the admin token (the only way participants are
marked synthetic) and keeps the codes in a state file, so a run that is interrupted and started again with
the same state file, study and seed re-enters every bot as the same participant, and each continues where
the server left it.
"""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path

import httpx

from analysis.bots.bot import Bot, BotResult, BotSettings
from analysis.bots.client import StudyClient


def default_state_file(slug: str, seed: int) -> Path:
    return Path("var") / "bots" / f"{slug}-seed{seed}.json"


async def _link_codes(
    client: StudyClient, settings: BotSettings, n: int, admin_token: str, state_file: Path
) -> list[str]:
    """The bots' link codes: those in ``state_file`` for this study and seed, plus new ones up to ``n``."""
    codes: list[str] = []
    if state_file.is_file():
        saved = json.loads(state_file.read_text(encoding="utf-8"))
        if (saved.get("study"), saved.get("seed")) != (settings.slug, settings.seed):
            raise ValueError(f"{state_file} belongs to study {saved.get('study')} seed {saved.get('seed')}")
        codes = list(saved["links"])
    if len(codes) < n:
        note = f"interject bots, seed {settings.seed}"
        codes += await client.create_synthetic_links(settings.slug, n - len(codes), admin_token, note)
        state_file.parent.mkdir(parents=True, exist_ok=True)
        payload = {"study": settings.slug, "seed": settings.seed, "url": settings.base_url, "links": codes}
        temporary = state_file.with_suffix(".tmp")
        temporary.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
        os.chmod(temporary, 0o600)
        temporary.replace(state_file)
    return codes[:n]


async def run_bots(
    settings: BotSettings, n: int, admin_token: str, concurrency: int = 2, state_file: Path | None = None
) -> list[BotResult]:
    """Run ``n`` bots, at most ``concurrency`` at once; every bot's result (raises if one fails)."""
    if n < 1 or concurrency < 1:
        raise ValueError("n and concurrency must be at least 1")
    state_file = state_file or default_state_file(settings.slug, settings.seed)
    limits = httpx.Limits(max_connections=max(4, 2 * concurrency))
    async with httpx.AsyncClient(base_url=settings.base_url, timeout=60, limits=limits) as http:
        codes = await _link_codes(StudyClient(http), settings, n, admin_token, state_file)
        gate = asyncio.Semaphore(concurrency)

        async def one(index: int) -> BotResult:
            async with gate:
                return await Bot(settings, index, codes[index], http).run()

        return list(await asyncio.gather(*(one(index) for index in range(n))))


def summary_lines(results: list[BotResult]) -> list[str]:
    """One line per bot: its persona, status, drives, answers acknowledged and interruptions."""
    lines = []
    for result in results:
        persona = result.persona
        acked = sum(len(record.acknowledged) for record in result.drives.values())
        lines.append(
            f"bot {result.index}: {result.status}, participant {result.participant_id}, lane {persona.preferred_lane}, "
            f"{persona.preferred_speed_m_s} m/s, priority {persona.priority}; {len(result.drives)} drives, "
            f"{acked} answers, {result.interruptions} interruptions"
        )
    return lines
