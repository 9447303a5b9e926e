"""An episode run in this process without server or socket: the uninterrupted reference for resume tests."""

from __future__ import annotations

from collections.abc import Callable

from backend.server.episodes.sim import EpisodeSim
from backend.server.episodes.spec import EpisodeSpec, FrameRow, StepOut, StoredDecision
from models.mlp import TaskConditionedMLP


def run_offline(
    spec: EpisodeSpec,
    network: TaskConditionedMLP,
    choose: Callable[[tuple[int, int]], int] = min,
    *,
    stop_at_step: int | None = None,
) -> tuple[EpisodeSim, list[StoredDecision], list[FrameRow]]:
    """Drive the episode as the runner does (decide; ask and learn, or execute), answering with ``choose``."""
    sim, history, steps = drive_offline(spec, network, choose, stop_at_step=stop_at_step)
    return sim, history, [row for step in steps for row in step.rows]


def drive_offline(
    spec: EpisodeSpec,
    network: TaskConditionedMLP,
    choose: Callable[[tuple[int, int]], int] = min,
    *,
    stop_at_step: int | None = None,
) -> tuple[EpisodeSim, list[StoredDecision], list[StepOut]]:
    """:func:`run_offline`, with every executed step whole (ego rows and reward features)."""
    sim = EpisodeSim(spec, network)
    history: list[StoredDecision] = []
    steps: list[StepOut] = []
    while sim.ended is None and (stop_at_step is None or sim.step_index < stop_at_step):
        decision = sim.decide(previews=False)
        if decision.kind == "query":
            chosen = choose(decision.pair)
            history.append(StoredDecision(decision.step, decision.sub, "query", decision.action, decision.pair, chosen))
            sim.answer(chosen)
            continue
        history.append(StoredDecision(decision.step, decision.sub, "act", decision.action))
        steps.append(sim.execute(decision.action, frames=False))
    return sim, history, steps
