"""A scripted participant: goes through every page of their plan over HTTP, as a browser would.

Episodes are ended by the ``finish(episode_id, token)`` seam: :func:`episode_finisher` calls
:func:`backend.server.services.episodes.finish_episode` (the episode runner's hook) with the test's own
connection to the database; :func:`socket_finisher` drives the episode over the real WebSocket.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx
from sqlalchemy import select

from backend.server.db.base import utcnow
from backend.server.db.engine import Database
from backend.server.db.models import Episode
from backend.server.protocol import ATTENTION_CHECK_ITEM_ID, Protocol
from backend.server.services.episodes import finish_episode
from backend.server.services.studies import ProtocolCache
from tests.server.stream_client import Drive, drive

GOOD_CONNECTION = {
    "round_trip_ms": 20.0,
    "throughput_mbit_s": 50.0,
    "viewport_width_px": 1280,
    "viewport_height_px": 720,
    "touch_only": False,
}
"""The connection check's report of a desktop browser on a good network (protocols with a screening page)."""


@dataclass
class Walk:
    """What one participant sent and received."""

    token: str
    participant_id: str
    answers: dict[str, dict[str, Any]] = field(default_factory=dict)
    bodies: list[Any] = field(default_factory=list)
    final_state: dict[str, Any] = field(default_factory=dict)
    episodes: list[str] = field(default_factory=list)


def answer_items(items: list[dict[str, Any]], rng: random.Random, attention: int | None) -> dict[str, Any]:
    answers: dict[str, Any] = {}
    for item in items:
        kind = item["kind"]
        if item["id"] == ATTENTION_CHECK_ITEM_ID and attention is not None:
            answers[item["id"]] = attention
        elif kind == "likert":
            answers[item["id"]] = rng.randint(1, item["points"])
        elif kind == "choice":
            answers[item["id"]] = rng.choice(item["options"])["value"]
        elif kind == "number":
            value = rng.uniform(item["min"], item["max"])
            answers[item["id"]] = round(value) if item["integer"] else round(value, 2)
        elif kind == "text":
            answers[item["id"]] = f"note {rng.randint(0, 10**6)}"
    return answers


Finisher = Callable[[str, str], None]


def episode_finisher(database: Database) -> Callable[..., None]:
    """End an episode by public id as the episode runner would, without driving it."""
    cache = ProtocolCache()

    def finish(episode_id: str, token: str | None = None) -> None:
        with database.session(write=True) as session:
            episode = session.scalars(select(Episode).where(Episode.public_id == episode_id)).one()
            finish_episode(session, cache, episode, utcnow())

    return finish


def socket_finisher(ws_url: str, drives: list[Drive] | None = None) -> Finisher:
    """Drive each episode to its end over the episode WebSocket (answering with :func:`lower_action`)."""

    def finish(episode_id: str, token: str) -> None:
        result = drive(ws_url, episode_id, token)
        if result.end is None:
            raise AssertionError(f"episode {episode_id} closed {result.close_code}: {result.close_reason}")
        if drives is not None:
            drives.append(result)

    return finish


def walk_participant(
    client: httpx.Client,
    slug: str,
    entry: dict[str, Any],
    finish: Finisher,
    protocol: Protocol,
    rng: random.Random,
    *,
    pass_attention: bool = True,
) -> Walk:
    """Enter and answer every page until the completion page."""
    response = client.post(f"/api/v1/studies/{slug}/entries", json=entry)
    response.raise_for_status()
    body = response.json()
    walk = Walk(token=body["token"], participant_id=body["state"]["participant_id"], bodies=[body])
    headers = {"Authorization": f"Bearer {walk.token}"}
    state = body["state"]
    expected = protocol.attention_check.expected if protocol.attention_check else None
    attention = expected if pass_attention or expected is None else (expected % 7) + 1
    for _ in range(200):
        page = next(p for p in state["pages"] if p["id"] == state["current_page_id"])
        if page["kind"] == "complete":
            break
        if page["kind"] == "consent":
            response = client.post(
                "/api/v1/participant/consent", json={"agree": True, "page_time_ms": 1200}, headers=headers
            )
        elif page["kind"] == "screening":
            response = client.post("/api/v1/participant/screening", json=GOOD_CONNECTION, headers=headers)
        elif page["kind"] == "instructions":
            response = client.post(f"/api/v1/participant/pages/{page['id']}/ack", json={}, headers=headers)
        elif page["kind"] == "survey":
            answers = answer_items(page["items"], rng, attention)
            walk.answers[page["id"]] = answers
            response = client.post(
                f"/api/v1/participant/surveys/{page['id']}",
                json={"answers": answers, "page_time_ms": rng.uniform(1000, 9000)},
                headers=headers,
            )
        elif page["kind"] == "episode":
            walk.episodes.append(page["episode_id"])
            episode = client.get(f"/api/v1/participant/episodes/{page['episode_id']}", headers=headers)
            episode.raise_for_status()
            walk.bodies.append(episode.json())
            finish(page["episode_id"], walk.token)
            response = client.get("/api/v1/participant/state", headers=headers)
        response.raise_for_status()
        state = response.json()
        walk.bodies.append(state)
    walk.final_state = state
    return walk


def strings_in(value: Any) -> list[str]:
    """Every key and string value in a JSON document."""
    if isinstance(value, dict):
        return [s for key, item in value.items() for s in [str(key), *strings_in(item)]]
    if isinstance(value, list):
        return [s for item in value for s in strings_in(item)]
    return [value] if isinstance(value, str) else []
