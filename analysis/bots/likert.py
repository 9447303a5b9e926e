"""How a simulated participant rates a car (the block's Likert items): a documented synthetic model.

While it drives a block, a bot records, per decision step, the car's lane and speed (the ``action``
messages) and every question (its step, its pair of actions, its two outcomes). From those, per block:

- ``adherence`` A: the fraction of steps in the preferred lane (``lane_match``) and the mean speed part of
  the reward, ``max(0, 1 - |v - desired| / tolerance)`` (``speed_match``), weighted 3:1 towards the stated
  priority;
- ``late_adherence``: A over the block's last episode (what "over time, the car adapted" is judged by);
- ``burden``: questions per simulated minute over 12 (one every 5 s), capped at 1;
- ``repetition``: the share of questions that repeat the previous question's pair at the next decision step
  (the paper's repetitive questions);
- ``reasonable``: the share of questions whose two options both avoid a crash and end in different places.

Latent scores in [0, 1] per item (paper's wording in brackets):

- ``important_points`` [asked at the important decision points] = 1 - 0.6 repetition - 0.4 burden
- ``reasonable_options`` [choices between reasonable options] = reasonable
- ``intelligent_questions`` [intelligently timed and picked] = mean of the two above
- ``adapted_well`` [adapted to my preferences] = late_adherence
- ``drove_well`` [drove the way I wanted] = A
- any other Likert item: the mean of those five.

A block without questions has repetition 0, burden 0 and reasonable 0.5. The answer to an item with
``points`` P is ``round(1 + (P - 1) * latent + noise)``, noise ~ Normal(0, 0.75) from the bot's seeded
generator, clipped to 1..P.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from analysis.bots.choice import Outcome
from analysis.bots.persona import Persona

NOISE_SD = 0.75
QUESTIONS_PER_MINUTE_CAP = 12.0
PRIORITY_SHARE = 0.75


@dataclass(frozen=True)
class Question:
    step: int
    pair: frozenset[str]
    left: Outcome
    right: Outcome


@dataclass
class EpisodeLog:
    """What the bot saw of one drive."""

    lanes: list[int] = field(default_factory=list)
    speeds_m_s: list[float] = field(default_factory=list)
    questions: list[Question] = field(default_factory=list)
    simulated_s: float = 0.0


def adherence(episodes: list[EpisodeLog], persona: Persona) -> float:
    """Priority-weighted mix of the lane and speed matches over the steps of ``episodes`` (0.5 with no steps)."""
    lanes = [lane for episode in episodes for lane in episode.lanes]
    speeds = np.array([speed for episode in episodes for speed in episode.speeds_m_s])
    if not lanes:
        return 0.5
    task = persona.task
    lane_match = float(np.mean([lane == persona.preferred_lane for lane in lanes]))
    speed_match = float(np.mean(np.maximum(0.0, 1.0 - np.abs(speeds - task.desired_speed) / task.speed_tolerance)))
    lane_share = PRIORITY_SHARE if persona.priority == "lane" else 1.0 - PRIORITY_SHARE
    return lane_share * lane_match + (1.0 - lane_share) * speed_match


def latent_scores(episodes: list[EpisodeLog], persona: Persona) -> dict[str, float]:
    """Each known item's latent score in [0, 1] (module docstring)."""
    questions = [q for episode in episodes for q in episode.questions]
    minutes = sum(episode.simulated_s for episode in episodes) / 60.0
    if questions:
        repeated = sum(
            1
            for episode in episodes
            for before, after in itertools.pairwise(episode.questions)
            if after.step == before.step + 1 and after.pair == before.pair
        )
        repetition = repeated / len(questions)
        burden = min(1.0, len(questions) / max(minutes, 1e-9) / QUESTIONS_PER_MINUTE_CAP)
        reasonable = float(
            np.mean([not q.left.crashed and not q.right.crashed and q.left != q.right for q in questions])
        )
    else:
        repetition, burden, reasonable = 0.0, 0.0, 0.5
    important = 1.0 - 0.6 * repetition - 0.4 * burden
    scores = {
        "important_points": important,
        "reasonable_options": reasonable,
        "intelligent_questions": (important + reasonable) / 2,
        "adapted_well": adherence(episodes[-1:], persona),
        "drove_well": adherence(episodes, persona),
    }
    return {name: float(np.clip(value, 0.0, 1.0)) for name, value in scores.items()}


def likert_answer(latent: float, points: int, rng: np.random.Generator) -> int:
    """``round(1 + (points - 1) * latent + noise)`` clipped to 1..points."""
    value = 1.0 + (points - 1) * latent + rng.normal(0.0, NOISE_SD)
    return int(np.clip(round(value), 1, points))


def rate_block(
    items: list[tuple[str, int]], episodes: list[EpisodeLog], persona: Persona, rng: np.random.Generator
) -> dict[str, int]:
    """Answers to the block's Likert ``items`` (id, points), in order."""
    scores = latent_scores(episodes, persona)
    overall = float(np.mean(list(scores.values())))
    return {item: likert_answer(scores.get(item, overall), points, rng) for item, points in items}
