"""The connection and device check after consent: compare what the browser measured with the protocol's
thresholds, store the figures, and let the participant on or screen them out.

A screened-out participant keeps their row (with the figures, for the researcher) but stops there: their status
is ``screened_out``, which counterbalancing does not count (:mod:`backend.server.assignment` counts only
active and completed participants), so their order's slot goes to the next person at once.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np

from backend.server.db.models import EntryKind, ParticipantStatus
from backend.server.errors import ConflictError, NotFoundError
from backend.server.plan import PageKind
from backend.server.protocol import Screening
from backend.server.schemas import ScreenedOutPublic, ScreeningReportCreate
from backend.server.services.context import ParticipantContext

DOWNLOAD_BYTES = 256 * 1024
"""Size of the check's download: about 2 s at the default 1 Mbit/s, so the link's speed, not its round trip,
dominates the measurement."""

DOWNLOAD_PAYLOAD = np.random.default_rng(20_271_401).bytes(DOWNLOAD_BYTES)
"""Fixed incompressible bytes (a seeded generator, the same on every instance), so a compressing proxy on the
way cannot make a slow link look fast."""

FAILURES = ("round_trip", "throughput", "viewport", "touch_only")


def failed_requirements(screening: Screening, report: ScreeningReportCreate) -> list[str]:
    """The requirements ``report`` does not meet, in :data:`FAILURES` order (empty: the participant passes)."""
    failed = []
    if report.round_trip_ms > screening.max_round_trip_ms:
        failed.append("round_trip")
    if report.throughput_mbit_s < screening.min_throughput_mbit_s:
        failed.append("throughput")
    if (
        report.viewport_width_px < screening.min_viewport_width_px
        or report.viewport_height_px < screening.min_viewport_height_px
    ):
        failed.append("viewport")
    if report.touch_only and not screening.allow_touch_only:
        failed.append("touch_only")
    return failed


def _same_report(ctx: ParticipantContext, report: ScreeningReportCreate) -> bool:
    participant = ctx.participant
    return (
        participant.screening_round_trip_ms == report.round_trip_ms
        and participant.screening_throughput_mbit_s == report.throughput_mbit_s
        and participant.screening_viewport_width_px == report.viewport_width_px
        and participant.screening_viewport_height_px == report.viewport_height_px
        and participant.screening_touch_only == report.touch_only
    )


def submit_report(ctx: ParticipantContext, report: ScreeningReportCreate, now: datetime) -> None:
    """Store the check's figures once and move on (passed) or screen the participant out (failed).

    A check already reported accepts the identical report again (a resent request after a lost response) and
    refuses a different one (409): the first figures stand. The caller commits.
    """
    index, page = ctx.page("screening")
    screening = ctx.protocol.screening
    if page.kind is not PageKind.SCREENING or screening is None:
        raise NotFoundError("this study has no connection check", code="page_not_found")
    participant = ctx.participant
    if participant.screened_at is not None:
        if not _same_report(ctx, report):
            raise ConflictError("the connection check was already reported", code="already_answered")
        return
    ctx.require_open(index)
    if index < participant.page_index:  # passed without figures: cannot happen, but never overwrite the past
        raise ConflictError("the connection check was already passed", code="already_answered")
    failed = failed_requirements(screening, report)
    participant.screening_round_trip_ms = report.round_trip_ms
    participant.screening_throughput_mbit_s = report.throughput_mbit_s
    participant.screening_viewport_width_px = report.viewport_width_px
    participant.screening_viewport_height_px = report.viewport_height_px
    participant.screening_touch_only = report.touch_only
    participant.screening_failed = ",".join(failed) if failed else None
    participant.screened_at = now
    if failed:
        participant.status = ParticipantStatus.SCREENED_OUT
    else:
        ctx.advance(now)


def screened_out_public(ctx: ParticipantContext) -> ScreenedOutPublic | None:
    """What a screened-out participant sees (None for everyone else)."""
    participant = ctx.participant
    screening = ctx.protocol.screening
    if participant.status != ParticipantStatus.SCREENED_OUT or screening is None:
        return None
    prolific = participant.entry_kind == EntryKind.PROLIFIC
    url = screening.screened_out.prolific_redirect_url
    failed = [name for name in (participant.screening_failed or "").split(",") if name in FAILURES]
    return ScreenedOutPublic(
        title=screening.screened_out.title,
        message=screening.screened_out.message,
        failed=failed,  # filtered to the literal's names above
        prolific=prolific,
        return_url=str(url) if prolific and url is not None else None,
    )
