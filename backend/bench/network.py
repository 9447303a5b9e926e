"""The participant's view over bad networks: frames drawn on arrival against the drive view's playout buffer.

A real ``interject serve`` (SQLite, the configured driving Q-library) sits behind the loopback shaping proxy
(backend/bench/netem/) with each named profile in turn; headless Chromium enters the bench study through the
proxy, drives one car and answers every question after a short think, and its page's timing ring
(frontend/src/drive/timings.ts, ``performance.now()``) gives the gaps between displayed live frames, each
question's time until its previews could play and each answer's time until its acknowledgement. Every
profile is driven twice in the same run, on the same seed: once with frames drawn on arrival (the baseline)
and once from the playout buffer (ours). Gaps across a question's pause or a reconnection are not frame gaps.
"""

from __future__ import annotations

import tempfile
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from backend.bench.netem import ShapingProxy, profile
from backend.bench.netem.participant import CHROMIUM, VIEWPORT, drive_first_car, launch, playout_script, timing_marks
from backend.bench.netem.timings import answer_to_ack, frame_gaps, percentile, query_to_previews
from backend.bench.report import BenchCase, BenchResult
from backend.bench.server import BenchServer
from backend.server.settings import PROJECT_ROOT

PROFILE_NAMES = ("good", "typical", "poor")
EPISODE_S = 20
GAP_LIMIT_MS = 100.0
QUERY_P = 0.3


def protocol_text(episode_s: float, query_p: float = QUERY_P) -> str:
    """The bench's study: anonymous entry, one ``episode_s`` drive with the Random method asking at each step
    with probability ``query_p``."""
    return textwrap.dedent(
        f"""\
        slug: netbench
        title: Network bench
        conditions:
          - {{id: bench, method: random, p: {query_p:g}}}
        episodes: {{per_condition: 1, duration_s: {episode_s:g}, seeds: [3], countdown_s: 1}}
        entry: {{prolific: false, links: false, anonymous: true}}
        consent: {{text: Bench.}}
        block_survey:
          title: About this car
          items: [{{id: ok, kind: likert, text: Fine.}}]
        """
    )


@dataclass(frozen=True)
class DriveFigures:
    """One drive's figures [ms] (NaN where the drive had none)."""

    p95_gap: float
    max_gap: float
    frames: int
    previews_median: float
    ack_median: float
    questions: int


def figures(marks: Sequence[dict[str, Any]]) -> DriveFigures:
    """The figures of one drive's timing marks."""
    gaps = frame_gaps(marks)
    previews = query_to_previews(marks)
    acks = answer_to_ack(marks)
    return DriveFigures(
        p95_gap=percentile(gaps, 95),
        max_gap=max(gaps, default=float("nan")),
        frames=sum(1 for mark in marks if mark["kind"] == "frame"),
        previews_median=percentile(previews, 50),
        ack_median=percentile(acks, 50),
        questions=len(previews),
    )


def measure(study_url: str, mode: str, browser: Any) -> DriveFigures:
    """One participant drive at ``study_url`` with the drive view in playout ``mode``."""
    context = browser.new_context(viewport=VIEWPORT)
    try:
        context.add_init_script(playout_script(mode))
        page = context.new_page()
        drive_first_car(page, study_url)
        return figures(timing_marks(page))
    finally:
        context.close()


def compare(server_port: int, name: str, seed: int, browser: Any) -> list[BenchCase]:
    """Profile ``name``: one drive drawn on arrival, one from the buffer, each through a fresh proxy that
    draws the same jitter and stalls (``seed``)."""
    shape = profile(name)
    results = {}
    for mode in ("arrival", "buffer"):
        with ShapingProxy(("127.0.0.1", server_port), shape, np.random.default_rng(seed)) as proxy:
            results[mode] = got = measure(f"{proxy.url}/s/netbench", mode, browser)
        stalls = proxy.to_client.stalls + proxy.to_server.stalls
        print(
            f"  {name} ({shape.describe()}), {mode}: p95 frame gap {got.p95_gap:.1f} ms (max {got.max_gap:.0f}, "
            f"{got.frames} frames), previews {got.previews_median:.0f} ms, ack {got.ack_median:.0f} ms "
            f"({got.questions} questions); {stalls} stalls",
            flush=True,
        )
    before, after = results["arrival"], results["buffer"]
    label = f"{name} ({shape.describe()})"
    return [
        BenchCase(f"p95 displayed-frame gap, {label}", after.p95_gap, before.p95_gap, "ms"),
        BenchCase(f"median query-to-previews, {label}", after.previews_median, before.previews_median, "ms"),
        BenchCase(f"median answer-to-ack, {label}", after.ack_median, before.ack_median, "ms"),
    ]


def run(
    profiles: Sequence[str] = PROFILE_NAMES, episode_s: float = EPISODE_S, seed: int = 0, query_p: float = QUERY_P
) -> BenchResult:
    """Each profile driven with frames on arrival, then with the playout buffer (``episode_s`` drives, a
    question at each step with probability ``query_p``)."""
    from playwright.sync_api import sync_playwright

    if not (PROJECT_ROOT / "frontend" / "dist" / "index.html").is_file():
        raise SystemExit("the network bench drives the browser app: build it first (`make frontend`)")
    if not Path(CHROMIUM).is_file():
        raise SystemExit(f"the network bench needs Chromium at {CHROMIUM} (INTERJECT_E2E_CHROMIUM; make provision)")
    cases: list[BenchCase] = []
    with tempfile.TemporaryDirectory(prefix="interject-netbench-") as folder:
        server = BenchServer(Path(folder), protocol_text(episode_s, query_p))
        try:
            with sync_playwright() as playwright:
                browser = launch(playwright)
                try:
                    for number, name in enumerate(profiles):
                        cases += compare(server.port, name, seed + number, browser)
                finally:
                    browser.close()
        finally:
            server.stop()
    return BenchResult(
        name="network",
        baseline=(
            "frames drawn on arrival, same run, same server and seed, through the same shaping proxy "
            f"(ours: the 15 Hz playout buffer; target p95 gap < {GAP_LIMIT_MS:g} ms; {episode_s:g} s drives)"
        ),
        cases=cases,
    )
