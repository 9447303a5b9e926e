"""What one server process holds for its requests (kept on ``app.state.interject``)."""

from __future__ import annotations

from dataclasses import dataclass

from backend.server.db.engine import Database
from backend.server.episodes.service import EpisodeService
from backend.server.ratelimit import RateLimits
from backend.server.services.studies import ProtocolCache
from backend.server.settings import Settings


@dataclass(frozen=True)
class ServerState:
    settings: Settings
    db: Database
    protocols: ProtocolCache
    admin_token: str
    study_slug: str
    """The study registered from the protocol file at start."""
    limits: RateLimits
    """Per-address and per-participant budgets (entries, failed authentications, events)."""
    episodes: EpisodeService
    """Simulation workers and running episodes (started by the app's lifespan)."""
