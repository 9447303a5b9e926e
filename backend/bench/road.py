"""Cost of one policy step of the driving world: the exact fast roads and lane markings against stock highway-env.

The first four rows race the three roads in one run, in lockstep on the same episodes: the vectorised road
(``fast=True``, :class:`~backend.envs.vectorroad.VectorRoad`) against the scalar fast road
(:class:`~backend.envs.fastroad.FastRoad` with the stock observation: ``fast=True`` before it) and against stock
highway-env, for the whole policy step and for the road's own work alone (``Road.act`` and ``Road.step`` of the
15 sub-steps). The baseline note records which form each exact-math kernel took on this CPU and the machine's load.

In the other rows both sides (the vectorised road, ``fast=True``, and stock, ``fast=False``) run the same episodes
(same seeds, same actions, stepped alternately) at the paper's configuration, in this process, timed in process
CPU seconds (the machine may be shared; CPU time is what decides how many participants a server holds). Cases:
the step with all 15 sub-step frames rendered off screen, the same plus PNG encoding, and a query (both options
previewed for one policy step, rendered, then the step); the stock side also draws with highway-env's own lane
markings. One row times a frame alone (fast lane markings against stock, same scene). Two more rows record the
codec choice of :mod:`backend.envs.frames` (PNG against JPEG at quality 80, per frame).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext

import numpy as np

from backend.bench.report import BenchCase, BenchResult
from backend.envs import exactmath
from backend.envs.fastroad import FastRoad
from backend.envs.frames import FrameEncoder
from backend.envs.highway import IDLE, LANE_LEFT, SLOWER, InterjectHighwayEnv
from backend.envs.lanegraphics import stock_lane_graphics

SEEDS = (0, 1, 2)
STEPS_PER_SEED = 8


def _actions(seed: int, n: int) -> list[int]:
    """Mostly IDLE, as a driving policy is, with some lane and speed changes."""
    rng = np.random.default_rng(seed)
    return [int(a) for a in rng.choice(5, size=n, p=[0.15, 0.4, 0.15, 0.15, 0.15])]


class ScalarFastRoadEnv(InterjectHighwayEnv):
    """The env as ``fast=True`` was before the vectorised road: the scalar fast road, the stock observation."""

    FAST_ROAD = FastRoad
    FAST_OBSERVATION = False


class _RoadClock:
    """CPU seconds an env's road spends in ``act`` and ``step`` (wraps the bound methods of that road object)."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def attach(self, env: InterjectHighwayEnv) -> None:
        road = env.road
        for name in ("act", "step"):
            method = getattr(road, name)

            def timed(*args, _method=method):
                start = time.process_time()
                try:
                    return _method(*args)
                finally:
                    self.seconds += time.process_time() - start

            setattr(road, name, timed)


def _three_roads() -> list[BenchCase]:
    """Vectorised road, scalar fast road and stock, stepped in lockstep: policy step and road work alone."""
    envs = {
        "vector": InterjectHighwayEnv(fast=True),
        "scalar": ScalarFastRoadEnv(fast=True),
        "stock": InterjectHighwayEnv(fast=False),
    }
    steps = {name: 0.0 for name in envs}
    clocks = {name: _RoadClock() for name in envs}
    count = 0

    def reset(seed: int) -> None:
        for name, env in envs.items():
            env.reset(seed=seed)
            clocks[name].attach(env)

    for seed in SEEDS:
        reset(seed)
        for action in _actions(seed, STEPS_PER_SEED):
            for name, env in envs.items():
                start = time.process_time()
                env.step(action)
                steps[name] += time.process_time() - start
            count += 1
            if envs["stock"].vehicle.crashed:  # the three are identical, so they end together
                reset(seed + 100)
    unit = "ms CPU per policy step"
    ms = {name: seconds / count * 1e3 for name, seconds in steps.items()}
    road_ms = {name: clock.seconds / count * 1e3 for name, clock in clocks.items()}
    return [
        BenchCase("policy step: vector road vs scalar fast road", ms["vector"], ms["scalar"], unit),
        BenchCase("policy step: vector road vs stock", ms["vector"], ms["stock"], unit),
        BenchCase(
            "road work (15 x act + step): vector vs scalar fast road", road_ms["vector"], road_ms["scalar"], unit
        ),
        BenchCase("road work (15 x act + step): vector vs stock", road_ms["vector"], road_ms["stock"], unit),
    ]


def _rendering_env(fast: bool) -> InterjectHighwayEnv:
    return InterjectHighwayEnv(fast=fast, render_mode="rgb_array")


def _capturing_env(fast: bool) -> InterjectHighwayEnv:
    return InterjectHighwayEnv(fast=fast, render_mode="rgb_array", capture_frames=True)


def _paired_costs(
    make_env: Callable[[bool], InterjectHighwayEnv],
    work: Callable[[InterjectHighwayEnv, int], None],
    seeds: Sequence[int],
    steps_per_seed: int,
) -> tuple[float, float]:
    """Mean CPU seconds of ``work(env, action)`` for the fast and the stock env, step by step in lockstep.

    Alternating the two sides step by step makes a neighbour's load on a shared machine fall on both alike.
    """
    envs = {True: make_env(True), False: make_env(False)}
    totals = {True: 0.0, False: 0.0}
    count = 0
    for seed in seeds:
        for env in envs.values():
            env.reset(seed=seed)
        for action in _actions(seed, steps_per_seed):
            for fast, env in envs.items():
                start = time.process_time()
                work(env, action)
                totals[fast] += time.process_time() - start
            count += 1
            if envs[False].vehicle.crashed:  # the two sides are identical, so they end together
                for env in envs.values():
                    env.reset(seed=seed + 100)
    return totals[True] / count, totals[False] / count


def _step(env: InterjectHighwayEnv, action: int) -> None:
    env.step(action)


def _step_encode(encoder: FrameEncoder) -> Callable[[InterjectHighwayEnv, int], None]:
    def work(env: InterjectHighwayEnv, action: int) -> None:
        env.step(action)
        encoder.encode_all(env.frames)

    return work


def _preview_pair(env: InterjectHighwayEnv, action: int) -> None:
    """What a query costs the server: both options previewed, then the chosen one executed."""
    env.preview(LANE_LEFT)
    env.preview(SLOWER)
    env.step(action)


def _frame_case(seeds: Sequence[int]) -> BenchCase:
    """One frame of the same scene drawn with the fast lane markings and with highway-env's, alternately."""
    env = InterjectHighwayEnv(render_mode="rgb_array")
    totals = {True: 0.0, False: 0.0}
    count = 0
    for seed in seeds:
        env.reset(seed=seed)
        for action in _actions(seed, 3):
            env.step(action)
            for _ in range(10):
                for fast in (True, False):
                    with nullcontext() if fast else stock_lane_graphics():
                        start = time.process_time()
                        env.capture_frame()
                        totals[fast] += time.process_time() - start
                count += 1
    return BenchCase(
        "frame drawn: fast vs stock lane markings",
        totals[True] / count * 1e3,
        totals[False] / count * 1e3,
        "ms per frame",
    )


def _codec_cases() -> list[BenchCase]:
    env = InterjectHighwayEnv(render_mode="rgb_array", capture_frames=True)
    env.reset(seed=0)
    frames: list[np.ndarray] = []
    for action in (IDLE, LANE_LEFT, IDLE):
        env.step(action)
        frames += env.frames
    results = {}
    for encoder in (FrameEncoder("png", 3), FrameEncoder("jpeg", 80)):
        start = time.process_time()
        blobs = [encoder.encode(frame) for frame in frames for _ in range(3)]
        seconds = (time.process_time() - start) / len(blobs)
        results[encoder.codec] = (seconds * 1e3, float(np.mean([len(blob) for blob in blobs])) / 1e3)
    return [
        BenchCase("frame size: PNG (ours) vs JPEG q80", results["png"][1], results["jpeg"][1], "kB per frame"),
        BenchCase("frame encode: PNG (ours) vs JPEG q80", results["png"][0], results["jpeg"][0], "ms per frame"),
    ]


def run(seeds: Sequence[int] = SEEDS, steps_per_seed: int = STEPS_PER_SEED) -> BenchResult:
    """Per-policy-step CPU cost of fast vs stock road, bare, rendered, rendered and encoded, and previews.

    ``seeds`` and ``steps_per_seed`` size the episodes (smaller ones for a smoke test).
    """
    encoder = FrameEncoder()
    load = os.getloadavg()[0]
    cases = _three_roads()
    specs: list[tuple[str, Callable[[bool], InterjectHighwayEnv], Callable[[InterjectHighwayEnv, int], None]]] = [
        ("policy step + 15 frames rendered", _capturing_env, _step),
        ("policy step + 15 frames rendered + PNG-encoded", _capturing_env, _step_encode(encoder)),
        ("query: 2 rendered 1 s previews + the step", _rendering_env, _preview_pair),
    ]
    for name, make_env, work in specs:
        ours, baseline = _paired_costs(make_env, work, seeds, steps_per_seed)
        cases.append(BenchCase(name, ours * 1e3, baseline * 1e3, "ms CPU per policy step"))
    cases.append(_frame_case(seeds))
    cases += _codec_cases()
    kernels = ", ".join(f"{name} {mode}" for name, mode in exactmath.modes().items())
    description = (
        "stock highway-env 1.12 Road and lane markings (same env, fast=False), same episodes; the first rows also"
        f" the scalar FastRoad; exact-math kernels: {kernels}; load average {load:.1f} at the start"
    )
    return BenchResult("road", description, cases)
