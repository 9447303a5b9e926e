"""How many real-time participant sessions one server holds: fast road against stock highway-env.

For each road, a real ``interject serve`` process (SQLite, the configured driving Q-library, one worker per
core) gets N simulated browsers over loopback at once (starts spread over one second): each enters
anonymously, opens its episode's WebSocket, answers every query after a short think time, and records when
each live frame arrives. A session count is *held* when the 95th percentile of the gaps between consecutive
live frames (gaps across a query pause excluded) stays under 100 ms; N grows until it is not. Both roads run
in the same invocation on the same machine; the count of sessions held is the throughput compared.
"""

from __future__ import annotations

import json
import os
import tempfile
import textwrap
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import httpx
import numpy as np

from backend.bench.report import BenchCase, BenchResult
from backend.bench.server import BenchServer
from backend.server.settings import Settings
from backend.server.ws.messages import FrameHeader, FrameKind

GAP_LIMIT_MS = 100.0
EPISODE_S = 10
LADDER = (2, 4, 6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48)
THINK_S = 0.5


def protocol_text(episode_s: float) -> str:
    """The bench's study: one anonymous participant, one ``episode_s`` drive with the Random method."""
    return textwrap.dedent(
        f"""\
        slug: bench
        title: Sessions bench
        conditions:
          - {{id: bench, method: random, p: 0.15}}
        episodes: {{per_condition: 1, duration_s: {episode_s:g}, seeds: [1], countdown_s: 0}}
        entry: {{prolific: false, links: false, anonymous: true}}
        consent: {{text: Bench.}}
        block_survey:
          title: Bench
          items: [{{id: ok, kind: likert, text: Fine.}}]
        """
    )


def _server(folder: Path, fast: bool, episode_s: float) -> BenchServer:
    """A fresh server (own SQLite file) for one road."""
    return BenchServer(folder, protocol_text(episode_s), {"INTERJECT_FAST_ROAD": "true" if fast else "false"})


def _session(url: str, delay_s: float, gaps: list[float], errors: list[str]) -> None:
    """One simulated browser: enter, drive the episode, answer every query after THINK_S."""
    from websockets.sync.client import connect

    time.sleep(delay_s)
    try:
        with httpx.Client(base_url=url, timeout=60) as client:
            token = client.post("/api/v1/studies/bench/entries", json={}).json()["token"]
            headers = {"Authorization": f"Bearer {token}"}
            client.post("/api/v1/participant/consent", json={"agree": True}, headers=headers).raise_for_status()
            state = client.get("/api/v1/participant/state", headers=headers).json()
        page = next(p for p in state["pages"] if p["id"] == state["current_page_id"])
        path = f"/api/v1/participant/episodes/{page['episode_id']}/stream"
        last: float | None = None
        with connect(url.replace("http", "ws") + path, max_size=2**22, open_timeout=60) as ws:
            ws.send(json.dumps({"type": "auth", "token": token}))
            while True:
                message = ws.recv(timeout=120)
                if isinstance(message, bytes):
                    header, _ = FrameHeader.unpack(message)
                    if header.kind is FrameKind.LIVE:
                        now = time.monotonic()
                        if last is not None:
                            gaps.append((now - last) * 1000)
                        last = now
                    continue
                body = json.loads(message)
                if body["type"] == "hello":
                    ws.send(json.dumps({"type": "start"}))
                elif body["type"] == "query":
                    last = None  # the pause is not a frame gap
                    time.sleep(THINK_S)
                    shown = time.time() * 1000
                    answer = {"type": "answer", "query_id": body["query_id"], "side": "left"}
                    ws.send(json.dumps(answer | {"shown_at_ms": shown, "answered_at_ms": shown + THINK_S * 1000}))
                elif body["type"] == "episode_end":
                    return
    except Exception as exc:  # a failed session makes the whole trial fail
        errors.append(f"{type(exc).__name__}: {exc}")


def _trial(server: BenchServer, sessions: int, rng: np.random.Generator) -> tuple[float, int]:
    """p95 frame gap [ms] of ``sessions`` simultaneous sessions, and how many failed."""
    gaps: list[float] = []
    errors: list[str] = []
    threads = [
        threading.Thread(target=_session, args=(server.url, float(delay), gaps, errors))
        for delay in rng.uniform(0, 1, sessions)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    p95 = float(np.percentile(gaps, 95)) if gaps else float("inf")
    return p95, len(errors)


def _capacity(
    fast: bool, rng: np.random.Generator, ladder: Sequence[int], episode_s: float
) -> tuple[int, dict[int, float]]:
    """Most sessions held (p95 gap under the limit, no failure) along ``ladder``, and each trial's p95."""
    held, p95s = 0, {}
    with tempfile.TemporaryDirectory(prefix="interject-bench-") as folder:
        server = _server(Path(folder), fast, episode_s)
        try:
            _trial(server, 1, rng)  # warm the workers up
            for sessions in ladder:
                p95, failed = _trial(server, sessions, rng)
                p95s[sessions] = p95
                road = "fast" if fast else "stock"
                print(f"  {road} road, {sessions} sessions: p95 frame gap {p95:.1f} ms, {failed} failed", flush=True)
                if failed or p95 >= GAP_LIMIT_MS:
                    break
                held = sessions
            if held == ladder[-1]:
                print(f"  {road} road held the ladder's top ({held}): its capacity may be higher", flush=True)
        finally:
            server.stop()
    return held, p95s


def run(ladder: Sequence[int] = LADDER, episode_s: float = EPISODE_S) -> BenchResult:
    """Sessions held by each road along ``ladder`` with ``episode_s`` drives (a short ladder for a smoke test)."""
    rng = np.random.default_rng(0)
    fast_held, fast_p95 = _capacity(True, rng, ladder, episode_s)
    stock_held, stock_p95 = _capacity(False, rng, ladder, episode_s)
    cases = [
        BenchCase(
            f"real-time sessions held (p95 frame gap < {GAP_LIMIT_MS:g} ms, {episode_s:g} s episodes)",
            fast_held,
            stock_held,
            "sessions",
            higher_is_better=True,
        )
    ]
    for sessions in sorted(set(fast_p95) & set(stock_p95)):
        cases.append(BenchCase(f"p95 frame gap, {sessions} sessions", fast_p95[sessions], stock_p95[sessions], "ms"))
    workers = Settings().episode_workers or os.cpu_count()
    return BenchResult(
        name="sessions",
        baseline=f"stock highway-env road in the same server, same run ({workers} workers, SQLite, loopback clients)",
        cases=cases,
    )
