"""One simulated participant: enters through its synthetic link, answers every page, drives every episode.

Everything it does is seeded: its persona from ``SeedSequence([seed, index])``, each survey's noise and each
query's Boltzmann draw from generators keyed by (seed, index, page or query), so a bot that is interrupted
and re-enters (same link code: the same participant) gives the same answers again, which the server takes
as the identical resubmission it is.
"""

from __future__ import annotations

import asyncio
import re
import zlib
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

from analysis.bots.choice import Outcome, Side
from analysis.bots.client import ServerError, StudyClient
from analysis.bots.likert import EpisodeLog, rate_block
from analysis.bots.persona import GENDERS, Persona, draw_persona
from analysis.bots.stream import DriveInterruptedError, DriveRecord, DriveRefusedError, drive
from analysis.teacher import Teacher

ATTENTION_CHECK_ITEM_ID = "attention_check"
LIKERT_LABELS = (
    "Strongly disagree",
    "Disagree",
    "Somewhat disagree",
    "Neither agree nor disagree",
    "Somewhat agree",
    "Agree",
    "Strongly agree",
)
"""The 7-point labels participants see (frontend/src/pages/survey.ts); the attention check names one."""


@dataclass(frozen=True)
class BotSettings:
    base_url: str
    slug: str
    seed: int = 0
    teacher: Teacher = field(default_factory=Teacher)
    """How the bots answer: an ``outcome`` teacher (the queries show each option's outcome, not its clip's
    sub-steps or the state, so other answer models and myopia are for the offline simulations)."""
    answer_time_scale: float = 0.2
    """Fraction of the teacher's response time a bot waits before answering (synthetic participants may be
    streamed faster than real time; 1 is real time)."""
    max_interruptions: int = 20

    def __post_init__(self) -> None:
        if self.teacher.answer_model != "outcome" or self.teacher.myopia is not None:
            raise ValueError("bots answer by the outcomes a query shows: an outcome teacher without myopia")
        if self.answer_time_scale < 0:
            raise ValueError("answer_time_scale must be >= 0")


@dataclass
class BotResult:
    index: int
    link_code: str
    persona: Persona
    participant_id: str | None = None
    status: str = "not started"
    drives: dict[str, DriveRecord] = field(default_factory=dict)
    """episode id -> what was sent and acknowledged."""
    surveys: dict[str, dict[str, Any]] = field(default_factory=dict)
    interruptions: int = 0


def _key(text: str) -> int:
    return zlib.crc32(text.encode())


class Bot:
    """Simulated participant number ``index`` of a run."""

    def __init__(self, settings: BotSettings, index: int, link_code: str, http: httpx.AsyncClient) -> None:
        self.settings = settings
        self.index = index
        self.client = StudyClient(http)
        persona_rng = np.random.default_rng([settings.seed, index])
        self.result = BotResult(index, link_code, draw_persona(persona_rng, GENDERS))
        self.blocks: dict[str, list[str]] = {}
        """block label -> its episode ids in driving order (what the block's Likert answers rate)."""
        self._token: str | None = None
        """The token of the bot's latest entry: its proof when it re-enters."""

    @property
    def persona(self) -> Persona:
        return self.result.persona

    def _rng(self, *parts: str) -> np.random.Generator:
        return np.random.default_rng([self.settings.seed, self.index, *(_key(part) for part in parts)])

    async def run(self) -> BotResult:
        """Take part until the completion page, re-entering after every interruption."""
        while True:
            try:
                await self._take_part()
                return self.result
            except (DriveInterruptedError, httpx.TransportError) as exc:
                self.result.interruptions += 1
                if self.result.interruptions > self.settings.max_interruptions:
                    raise RuntimeError(f"bot {self.index} interrupted too often: {exc}") from exc
                await asyncio.sleep(min(5.0, 0.5 * self.result.interruptions))

    async def _take_part(self) -> None:
        token, state = await self.client.enter(self.settings.slug, self.result.link_code, self._token)
        self._token = token
        self.result.participant_id = state["participant_id"]
        for _ in range(1000):
            self.result.status = state["status"]
            if state["status"] != "active":
                return
            page = next(p for p in state["pages"] if p["id"] == state["current_page_id"])
            if page["kind"] == "complete":
                self.result.status = "completed"
                return
            state = await self._page(token, page)
        raise RuntimeError(f"bot {self.index} did not reach the end of its plan")

    async def _page(self, token: str, page: dict[str, Any]) -> dict[str, Any]:
        page_time = float(self._rng("page-time", page["id"]).uniform(1500, 9000))
        try:
            if page["kind"] == "consent":
                return await self.client.consent(token, page_time)
            if page["kind"] == "screening":
                return await self.client.screen(token, page_time)
            if page["kind"] == "instructions":
                return await self.client.acknowledge(token, page["id"], page_time)
            if page["kind"] == "survey":
                answers = self._survey(page)
                self.result.surveys[page["id"]] = answers
                return await self.client.submit(token, page["id"], answers, page_time)
            if page["kind"] == "episode":
                await self._drive(token, page)
                return await self.client.state(token)
        except DriveRefusedError:  # e.g. the drive ended on a connection the bot lost: the state says where it is
            return await self.client.state(token)
        except ServerError as exc:
            if exc.status != 409:  # 409: the study moved on (e.g. a resubmission after an interruption)
                raise
            return await self.client.state(token)
        raise RuntimeError(f"unknown page kind {page['kind']}")

    # -- drives ---------------------------------------------------------------------------------------------

    async def _drive(self, token: str, page: dict[str, Any]) -> None:
        episode_id = page["episode_id"]
        record = self.result.drives.setdefault(episode_id, DriveRecord())
        if page.get("block_label") and not page.get("is_practice"):
            episodes = self.blocks.setdefault(page["block_label"], [])
            if episode_id not in episodes:
                episodes.append(episode_id)

        async def choose(query: dict[str, Any]) -> Side:
            rng = self._rng("query", episode_id, query["query_id"])
            teacher = self.settings.teacher
            await asyncio.sleep(teacher.response_time.sample(rng) * self.settings.answer_time_scale)
            left, right = (Outcome.from_message(query[side]["outcome"]) for side in ("left", "right"))
            utilities = (
                teacher.clip_utility([left], self.persona.task),
                teacher.clip_utility([right], self.persona.task),
            )
            return "left" if teacher.prefers_first(*utilities, rng) else "right"

        await drive(self.settings.base_url, episode_id, token, choose, record)

    # -- surveys --------------------------------------------------------------------------------------------

    def _survey(self, page: dict[str, Any]) -> dict[str, Any]:
        rng = self._rng("survey", page["id"])
        items = page["items"]
        answers: dict[str, Any] = {}
        likert = [(item["id"], int(item["points"])) for item in items if item["kind"] == "likert"]
        if page.get("block_label") and likert:
            logs = [
                self.result.drives[e].log for e in self.blocks.get(page["block_label"], []) if e in self.result.drives
            ]
            answers.update(rate_block(likert, logs or [EpisodeLog()], self.persona, rng))
        for item in items:
            value = self._item(item, rng, answers.get(item["id"]))
            if value is not None:
                answers[item["id"]] = value
        return answers

    def _item(self, item: dict[str, Any], rng: np.random.Generator, rated: int | None) -> Any:
        persona, kind, item_id = self.persona, item["kind"], item["id"]
        if item_id == ATTENTION_CHECK_ITEM_ID:
            return _attention_answer(item["text"], int(item.get("points", 7)))
        if kind == "likert":
            return rated if rated is not None else int(rng.integers(1, int(item["points"]) + 1))
        if kind == "choice":
            values = [option["value"] for option in item["options"]]
            wanted = {"preferred_lane": str(persona.preferred_lane), "priority": persona.priority}.get(item_id)
            if item_id == "gender":
                wanted = persona.gender
            return wanted if wanted in values else str(rng.choice(values))
        if kind == "number":
            if item_id == "preferred_speed_m_s":
                value = min(max(persona.preferred_speed_m_s, item["min"]), item["max"])
            else:
                value = float(rng.uniform(item["min"], item["max"]))
            return round(value) if item.get("integer") else round(value, 1)
        if kind == "text":
            return "synthetic participant" if item.get("required", True) else None
        return None


def _attention_answer(text: str, points: int) -> int:
    """The point whose label the attention check quotes (longest label first: 'Agree' is in 'Somewhat agree')."""
    for label in sorted(LIKERT_LABELS, key=len, reverse=True):
        if re.search(rf"['\"‘“]{re.escape(label)}['\"’”]", text, flags=re.IGNORECASE):
            return LIKERT_LABELS.index(label) + 1
    return (points + 1) // 2
