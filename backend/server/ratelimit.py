"""Per-client and per-participant rate limits (the ``limits`` package, moving windows kept in memory).

Three budgets, each configured in :class:`~backend.server.settings.Settings` in ``limits``' syntax
(``"20/minute;200/hour"``: every window must have room):

- ``entries``: new participants per client address (anonymous entries, Prolific ids, invitation links). A
  resumption creates nobody and is not counted; synthetic links (the researcher's simulated participants)
  are exempt.
- ``failed_auth``: failed authentications per client address (an unknown participant token, a wrong admin
  token, an unknown link code). Once the budget is spent, *every* authentication from that address is
  refused until the window has room again, so guessing costs the guesser time, as fail2ban does.
- ``events``: client events per participant (the HTTP batch route and the episode socket together).
- ``screening``: connection-check requests per participant (pings and the fixed-size download), so a token
  cannot turn the check into a bandwidth sink.

Counters live in this process: behind a proxy with N instances each instance counts on its own (an address
may reach N times a budget). A refusal is a :class:`~backend.server.errors.RateLimitedError` (429, with
``Retry-After``; WebSocket close 4429).
"""

from __future__ import annotations

import math
import time

from limits import RateLimitItem
from limits.storage import MemoryStorage
from limits.strategies import MovingWindowRateLimiter

from backend.server.errors import RateLimitedError
from backend.server.settings import Settings


class RateLimits:
    """The server's budgets and their counters."""

    def __init__(self, settings: Settings) -> None:
        self._limiter = MovingWindowRateLimiter(MemoryStorage())
        self.entries = settings.rate_limits("rate_limit_entries")
        self.failed_auth = settings.rate_limits("rate_limit_failed_auth")
        self.events = settings.rate_limits("rate_limit_events")
        self.screening = settings.rate_limits("rate_limit_screening")

    def _retry_after_s(self, windows: list[RateLimitItem], *key: str) -> int:
        reset = max(self._limiter.get_window_stats(window, *key).reset_time for window in windows)
        return max(1, math.ceil(reset - time.time()))

    def _spend(self, windows: list[RateLimitItem], key: tuple[str, ...], cost: int, refusal: str, code: str) -> None:
        """Take ``cost`` from every window, or refuse (nothing taken) when one of them lacks room."""
        if not all(self._limiter.test(window, *key, cost=cost) for window in windows):
            raise RateLimitedError(refusal, code=code, retry_after_s=self._retry_after_s(windows, *key))
        for window in windows:
            self._limiter.hit(window, *key, cost=cost)

    def spend_entry(self, client: str) -> None:
        """Count a new participant created from ``client``; 429 when its budget is spent."""
        self._spend(
            self.entries,
            ("entry", client),
            1,
            "too many new participants from your network; please try again later",
            "too_many_entries",
        )

    def check_authentication(self, client: str) -> None:
        """Refuse every authentication from ``client`` while its failed attempts fill a window."""
        key = ("failed_auth", client)
        if not all(self._limiter.test(window, *key) for window in self.failed_auth):
            raise RateLimitedError(
                "too many failed sign-in attempts from your network; please try again later",
                code="too_many_failed_attempts",
                retry_after_s=self._retry_after_s(self.failed_auth, *key),
            )

    def record_failed_authentication(self, client: str) -> None:
        for window in self.failed_auth:
            self._limiter.hit(window, "failed_auth", client)

    def spend_events(self, participant_id: int, count: int) -> None:
        """Count ``count`` client events of one participant; 429 (none stored) when they do not fit."""
        self._spend(
            self.events,
            ("events", str(participant_id)),
            count,
            "too many events in a short time; send them later",
            "too_many_events",
        )

    def spend_screening(self, participant_id: int) -> None:
        """Count one connection-check request (ping or download) of a participant; 429 past the budget."""
        self._spend(
            self.screening,
            ("screening", str(participant_id)),
            1,
            "too many connection checks in a short time; please wait a moment",
            "too_many_checks",
        )


def client_address(scope_client: tuple[str, int] | None) -> str:
    """The address a request or socket came from (after a trusted proxy's X-Forwarded-For), for the budgets."""
    return scope_client[0] if scope_client else "unknown"
