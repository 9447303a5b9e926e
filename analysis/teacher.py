"""Simulated people who answer the robot's queries: one model for the sweeps, calibration, bots and power analysis.

A :class:`Teacher` is what it values (its *answer model*) and how it errs. The imperfections are the simulated
teachers of B-Pref (Lee, Smith, Dragan and Abbeel, "B-Pref: Benchmarking Preference-Based Reinforcement
Learning", NeurIPS Datasets and Benchmarks 2021), which the preference-learning literature uses to stand in
for people:

- ``beta``, rationality (B-Pref's "stochastic" teacher): the Boltzmann precision of Eq. 1 over the teacher's
  own utilities. The robot assumes beta = 10 (the paper's); a teacher may be more or less consistent.
- ``mistake``, the probability that an answer comes out the other way (B-Pref's "mistake" teacher, epsilon).
- ``myopia``, B-Pref's "myopic" teacher: the outcome at sub-step t of an option's preview clip weighs
  ``myopia ** (T - t)``, so later moments count more. ``None`` judges by where the clip ends only, which is
  the outcome a query shows (today's bots); 1 weighs the whole clip equally.
- ``indifference``, B-Pref's "equal" teacher: options whose utilities differ by less than this look the same,
  and the answer is a coin flip.
- ``response_time``: how long an answer takes, log-normal (answer times are right-skewed and positive; the
  median and spread are assumptions, documented in :class:`ResponseTime`).

Answer models (what the utilities are):

- ``outcome``: where the two one-second previews leave the car (lane, speed, crash), scored by the person's
  stated-preference task (:mod:`analysis.bots.choice`); independent of every network.
- ``people_q``: Q(s, a; omega) of the *people model*, a task-conditioned network trained apart from the robot's
  (another seed, other hyperparameters; ``models/pretrained/driving_people/``), at the true task. The robot
  never sees it, and its loader refuses it as a robot library (:func:`models.driving.artifact.load_network`).
- ``robot_q``: Q of the robot's own network at the true task: the paper's simulated expert, whose model of
  the person is exactly right. Kept to reproduce the paper's setting and the sweeps committed with it.

Utilities, and so ``beta`` and ``indifference``, are in the answer model's own units: reward units for
``outcome`` (an unnormalised reward per step), Q units (discounted sums of normalised reward) for the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from analysis.bots.choice import Outcome, outcome_utility
from backend.envs.tasks import DrivingTask
from backend.querying.human import preference_probability

AnswerModel = Literal["outcome", "people_q", "robot_q"]
ANSWER_MODELS: tuple[AnswerModel, ...] = ("outcome", "people_q", "robot_q")


@dataclass(frozen=True)
class ResponseTime:
    """Log-normal answer times: ``floor_s + LogNormal(log(median_s - floor_s), sigma)`` seconds.

    The defaults are assumptions of this project, not measurements: a median of 2.5 s and sigma 0.5 put 90%
    of answers between about 1.4 and 5.3 s for a choice between two short clips, with nobody faster than
    the 0.3 s it takes to press a key at all.
    """

    median_s: float = 2.5
    sigma: float = 0.5
    floor_s: float = 0.3

    def __post_init__(self) -> None:
        if not (self.median_s > self.floor_s >= 0 and self.sigma >= 0):
            raise ValueError("a response time needs median_s > floor_s >= 0 and sigma >= 0")

    def sample(self, rng: np.random.Generator) -> float:
        """One answer time [s]."""
        return self.floor_s + float(rng.lognormal(math.log(self.median_s - self.floor_s), self.sigma))

    def scaled(self, factor: float) -> ResponseTime:
        """The same distribution ``factor`` times faster or slower (bots in tests answer in a fraction of it)."""
        return ResponseTime(self.median_s * factor, self.sigma, self.floor_s * factor)


@dataclass(frozen=True)
class Teacher:
    """A simulated person: an answer model and B-Pref's imperfections (module docstring)."""

    answer_model: AnswerModel = "outcome"
    beta: float = 10.0
    """Boltzmann precision over the teacher's utilities (the robot assumes 10)."""
    mistake: float = 0.0
    """Probability that an answer is flipped."""
    myopia: float | None = None
    """Weight ``myopia ** (T - t)`` of a preview's sub-step t (``outcome`` only); None: the clip's end only."""
    indifference: float = 0.0
    """Utility difference under which the teacher answers at random."""
    response_time: ResponseTime = field(default_factory=ResponseTime)

    def __post_init__(self) -> None:
        if self.answer_model not in ANSWER_MODELS:
            raise ValueError(f"unknown answer model {self.answer_model!r}; one of {', '.join(ANSWER_MODELS)}")
        if self.beta < 0 or not 0.0 <= self.mistake <= 1.0 or self.indifference < 0:
            raise ValueError("a teacher needs beta >= 0, 0 <= mistake <= 1 and indifference >= 0")
        if self.myopia is not None and (self.answer_model != "outcome" or not 0.0 < self.myopia <= 1.0):
            raise ValueError("myopia is a weight in (0, 1] over a preview's sub-steps: outcome teachers only")

    def probability_first(self, u_first: float, u_second: float) -> float:
        """Probability of answering "the first": Boltzmann (or a coin when indifferent), then the mistakes."""
        if abs(u_first - u_second) < self.indifference:
            rational = 0.5
        else:
            rational = float(preference_probability(u_first, u_second, self.beta))
        return rational * (1.0 - self.mistake) + (1.0 - rational) * self.mistake

    def prefers_first(self, u_first: float, u_second: float, rng: np.random.Generator) -> bool:
        """One answer. A single uniform draw decides it, whatever the imperfections, so teachers that differ
        only in beta or mistakes answer on common random numbers (the robustness grid compares them so);
        flipping a Boltzmann answer with probability ``mistake`` has the same distribution."""
        return bool(rng.random() < self.probability_first(u_first, u_second))

    def clip_utility(self, outcomes: Sequence[Outcome], task: DrivingTask) -> float:
        """An ``outcome`` teacher's utility of a preview clip, from its sub-steps' outcomes in order."""
        if self.answer_model != "outcome":
            raise ValueError(f"a {self.answer_model} teacher scores actions by Q, not clips")
        if not outcomes:
            raise ValueError("a preview clip has at least one sub-step")
        if self.myopia is None:
            return outcome_utility(outcomes[-1], task)
        weights = self.myopia ** np.arange(len(outcomes) - 1, -1, -1, dtype=float)
        values = np.array([outcome_utility(outcome, task) for outcome in outcomes])
        return float(weights @ values / weights.sum())

    def describe(self) -> str:
        """A short label for tables and logs, e.g. ``outcome, beta 5, mistakes 0.1``."""
        parts = [self.answer_model, f"beta {self.beta:g}"]
        if self.mistake:
            parts.append(f"mistakes {self.mistake:g}")
        if self.myopia is not None:
            parts.append(f"myopia {self.myopia:g}")
        if self.indifference:
            parts.append(f"indifference {self.indifference:g}")
        return ", ".join(parts)


def parse_teacher(text: str) -> Teacher:
    """A teacher from ``key=value`` pairs separated by commas (the ``--teacher`` option), e.g.
    ``model=people_q,beta=5,mistake=0.1``; keys: model, beta, mistake, myopia, indifference, rt_median,
    rt_sigma. An empty text is the default teacher."""
    values: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in TEACHER_KEYS:
            raise ValueError(f"teacher settings are key=value pairs with keys {', '.join(TEACHER_KEYS)}, not {item!r}")
        values[key.strip()] = value.strip()
    default = Teacher()
    model = values.get("model", default.answer_model)
    if model not in ANSWER_MODELS:
        raise ValueError(f"unknown answer model {model!r}; one of {', '.join(ANSWER_MODELS)}")
    response = ResponseTime(
        median_s=float(values.get("rt_median", default.response_time.median_s)),
        sigma=float(values.get("rt_sigma", default.response_time.sigma)),
    )
    return Teacher(
        answer_model=next(m for m in ANSWER_MODELS if m == model),
        beta=float(values.get("beta", default.beta)),
        mistake=float(values.get("mistake", default.mistake)),
        myopia=float(values["myopia"]) if "myopia" in values else None,
        indifference=float(values.get("indifference", default.indifference)),
        response_time=response,
    )


TEACHER_KEYS = ("model", "beta", "mistake", "myopia", "indifference", "rt_median", "rt_sigma")
