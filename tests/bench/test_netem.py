"""The shaping proxy and its profiles: the schedule each packet gets (pure, on a made-up clock), and real
loopback connections relayed through it (bytes, order, end of input, an HTTP request and a WebSocket)."""

from __future__ import annotations

import asyncio
import math
import socket
import threading
from collections.abc import Iterator

import numpy as np
import pytest

from backend.bench.netem import PROFILES, NetworkProfile, ShapingProxy, profile
from backend.bench.netem.proxy import PACKET_BYTES, LinkSchedule, LinkStats


def _direction(shape: NetworkProfile, seed: int = 0) -> LinkSchedule:
    return LinkSchedule(shape, np.random.default_rng(seed), LinkStats())


def test_the_named_profiles_are_the_issues():
    assert list(PROFILES) == ["good", "typical", "poor"]
    assert (profile("good").rtt_ms, profile("good").jitter_ms) == (30, 0)
    assert (profile("typical").rtt_ms, profile("typical").jitter_ms) == (120, 30)
    poor = profile("poor")
    assert (poor.rtt_ms, poor.jitter_ms, poor.stall_p, poor.bandwidth_bps) == (250, 80, 0.01, 1e6)
    assert poor.describe() == "250 +- 80 ms, 1% stalls, 1 Mbit/s"
    assert profile("good").describe() == "30 ms"
    with pytest.raises(ValueError, match="unknown network profile 'lunar'"):
        profile("lunar")


@pytest.mark.parametrize(
    "bad",
    [
        {"rtt_ms": -1},
        {"jitter_ms": -5},
        {"stall_p": 1.5},
        {"stall_ms": (500.0, 100.0)},
        {"bandwidth_bps": 0},
        {"queue_s": 0},
    ],
)
def test_a_profile_that_cannot_be_is_refused(bad):
    with pytest.raises(ValueError, match="profile x"):
        NetworkProfile("x", **{"rtt_ms": 100.0, **bad})


def test_without_jitter_every_packet_takes_half_the_round_trip():
    link = _direction(NetworkProfile("flat", rtt_ms=80))
    assert [link.schedule(now, 100) for now in (0.0, 0.5, 1.0)] == pytest.approx([0.04, 0.54, 1.04])


def test_jitter_has_the_profiles_spread_but_never_reorders_packets():
    shape = NetworkProfile("jittery", rtt_ms=250, jitter_ms=80)
    link = _direction(shape, seed=4)
    times = np.arange(4000) * 0.2  # far apart: the in-order rule seldom binds, so delays show their spread
    delays = np.array([link.schedule(now, 100) for now in times]) - times
    assert delays.mean() == pytest.approx(0.125, abs=0.005)
    assert delays.std() == pytest.approx(0.080 / 2 / math.sqrt(2), rel=0.1)  # one way: half the round trip's
    assert delays.min() >= 0
    close = _direction(shape, seed=4)
    deliveries = [close.schedule(now, 100) for now in np.arange(2000) * 0.001]  # a burst: order binds
    assert deliveries == sorted(deliveries)


def test_the_bandwidth_cap_spaces_packets_by_their_size():
    link = _direction(NetworkProfile("thin", rtt_ms=0, bandwidth_bps=1e6))
    deliveries = [link.schedule(0.0, PACKET_BYTES) for _ in range(10)]
    wire = 8 * PACKET_BYTES / 1e6
    assert deliveries == pytest.approx([wire * (k + 1) for k in range(10)])
    assert link.backlog_s(0.0) == pytest.approx(10 * wire)
    assert link.backlog_s(1.0) == 0


def test_stalls_hold_everything_behind_them_and_follow_the_seed():
    shape = NetworkProfile("stally", rtt_ms=0, stall_p=0.05, stall_ms=(200, 400))

    def run(seed: int) -> tuple[list[float], int]:
        link = _direction(shape, seed)
        times = [link.schedule(k * 0.01, 100) for k in range(2000)]
        return times, link.stats.stalls

    times, stalls = run(7)
    assert run(7) == (times, stalls)
    assert run(8) != (times, stalls)
    assert 60 < stalls < 140  # about 5% of 2000
    waits = np.diff(times)
    assert waits.min() >= 0
    # each stall pauses delivery once, for 200-400 ms, before its own packet (the first packet has no gap before)
    assert stalls - 1 <= (waits >= 0.2 - 1e-9).sum() <= stalls
    assert waits.max() <= 0.4 + 0.01 + 1e-9
    assert np.sort(waits)[:-stalls].max() <= 0.01 + 1e-9  # everything else keeps its pace


def test_packets_are_counted_per_direction():
    stats = LinkStats()
    link = LinkSchedule(NetworkProfile("n", rtt_ms=10), np.random.default_rng(0), stats)
    link.schedule(0.0, 10)
    link.schedule(0.0, 20)
    assert (stats.bytes, stats.packets, stats.stalls) == (30, 2, 0)


@pytest.fixture
def echo_server() -> Iterator[tuple[str, int]]:
    """A loopback TCP server that echoes every connection back until its end of input."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            threading.Thread(target=echo, args=(conn,), daemon=True).start()

    def echo(conn: socket.socket) -> None:
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)
            conn.shutdown(socket.SHUT_WR)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield listener.getsockname()
    stop.set()
    thread.join(timeout=5)
    listener.close()


def test_the_proxy_relays_every_byte_in_order_both_ways_and_passes_the_end_on(echo_server):
    shape = NetworkProfile("poorish", rtt_ms=20, jitter_ms=10, stall_p=0.02, stall_ms=(10, 30), bandwidth_bps=20e6)
    payload = np.random.default_rng(1).bytes(300_000)
    with ShapingProxy(echo_server, shape, np.random.default_rng(2)) as proxy:
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=30) as conn:
            conn.sendall(payload)
            conn.shutdown(socket.SHUT_WR)
            received = bytearray()
            while chunk := conn.recv(65536):  # ends only when the echo's end of input came through
                received += chunk
        assert bytes(received) == payload
        assert proxy.connections == 1
        assert proxy.to_server.bytes == proxy.to_client.bytes == len(payload)
        assert proxy.to_server.packets >= len(payload) / PACKET_BYTES


def test_the_round_trip_through_the_proxy_is_at_least_the_profiles(echo_server):
    import time

    with ShapingProxy(echo_server, NetworkProfile("slow", rtt_ms=200), np.random.default_rng(0)) as proxy:
        conn = socket.create_connection(("127.0.0.1", proxy.port), timeout=30)
        with conn:
            started = time.monotonic()
            conn.sendall(b"ping")
            assert conn.recv(16) == b"ping"
            assert time.monotonic() - started >= 0.2  # a lower bound: the proxy never delivers early


def test_a_refused_upstream_closes_the_client_and_the_proxy_stops_cleanly():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed_port = probe.getsockname()[1]
    proxy = ShapingProxy(("127.0.0.1", closed_port), profile("good"), np.random.default_rng(0))
    proxy.start()
    try:
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=10) as conn:
            assert conn.recv(16) == b""
    finally:
        proxy.stop()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", proxy.port), timeout=2).close()
    proxy.stop()  # twice is harmless


def test_http_and_a_websocket_cross_the_proxy():
    """A real ASGI server (uvicorn) behind the poor profile: an HTTP request and a WebSocket echo."""
    import httpx
    import uvicorn
    from starlette.applications import Starlette
    from starlette.responses import PlainTextResponse
    from starlette.routing import Route, WebSocketRoute
    from starlette.websockets import WebSocket
    from websockets.sync.client import connect

    async def hello(_request: object) -> PlainTextResponse:
        return PlainTextResponse("hello " * 2000)

    async def echo(ws: WebSocket) -> None:
        await ws.accept()
        while True:
            message = await ws.receive()
            if message["type"] == "websocket.disconnect":
                return
            if message.get("bytes") is not None:
                await ws.send_bytes(message["bytes"])
            else:
                await ws.send_text(message["text"])

    app = Starlette(routes=[Route("/hello", hello), WebSocketRoute("/echo", echo)])
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=lambda: asyncio.run(server.serve()), daemon=True)
    thread.start()
    try:
        for _ in range(100):
            if server.started:
                break
            threading.Event().wait(0.05)
        assert server.started
        with ShapingProxy(("127.0.0.1", port), profile("poor"), np.random.default_rng(3)) as proxy:
            response = httpx.get(f"{proxy.url}/hello", timeout=30)
            assert response.status_code == 200
            assert response.text == "hello " * 2000
            frames = [np.random.default_rng(k).bytes(3000) for k in range(20)]
            with connect(f"ws://127.0.0.1:{proxy.port}/echo", open_timeout=30) as ws:
                for frame in frames:
                    ws.send(frame)
                assert [ws.recv(timeout=30) for _ in frames] == frames  # in order, intact
                ws.send("done")
                assert ws.recv(timeout=30) == "done"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
