"""The typed schema of a study protocol (one YAML file per study).

A protocol is data, not code: the conditions (method, its parameter, beta, repeat rule), how many episodes
each condition gets and with which seeds, how condition orders are counterbalanced, the consent text, the
surveys, the practice episode, the completion code and the query-timeout policy. The same models give
the JSON Schema committed as ``study_protocols/protocol.schema.json`` for editors.

Units are in field names (``_s`` seconds, ``_m_s`` metres per second) and descriptions.
"""

from __future__ import annotations

import string
from abc import ABC, abstractmethod
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    HttpUrl,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    StringConstraints,
    field_validator,
    model_validator,
)

from backend.envs.scenarios import ScenarioOrder, design_rows, scenario_order, shuffle_generator
from backend.querying import RepeatRule

Slug = Annotated[str, StringConstraints(pattern=r"^[a-z0-9][a-z0-9-]{0,62}$")]
Identifier = Annotated[str, StringConstraints(pattern=r"^[a-z][a-z0-9_]{0,39}$")]
ShortText = Annotated[str, StringConstraints(min_length=1, max_length=300)]
LongText = Annotated[str, StringConstraints(min_length=1, max_length=20_000)]

ATTENTION_CHECK_ITEM_ID = "attention_check"
"""Item id under which the attention check's answer is stored; no survey item may use it."""

MAX_CONDITIONS = 6


class ProtocolModel(BaseModel):
    """Base of every protocol model: unknown keys are errors (a typo must not silently vanish)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class SemanticProblemsError(ValueError):
    """Cross-field problems of a protocol, each with its own location (path inside the protocol)."""

    def __init__(self, problems: list[tuple[tuple[str | int, ...], str]]):
        super().__init__("; ".join(message for _, message in problems))
        self.problems = problems


# ---- conditions -------------------------------------------------------------------------------------------


class ConditionBase(ProtocolModel, ABC):
    id: Identifier = Field(description="Researcher-facing name of the condition; never sent to participants.")
    beta: PositiveFloat = Field(10.0, description="Precision of the robot's Boltzmann model of the person (Eq. 1).")
    repeat_rule: RepeatRule = Field(
        RepeatRule.EXCLUDE, description="What to do when the robot's next query at a state is the pair just answered."
    )
    seeds: list[NonNegativeInt] | None = Field(
        None, description="This condition's episode seeds; default: episodes.seeds (same scenarios everywhere)."
    )

    @field_validator("repeat_rule")
    @classmethod
    def _never_repeat_to_people(cls, rule: RepeatRule) -> RepeatRule:
        if rule is RepeatRule.ALLOW:
            raise ValueError(
                "repeat_rule 'allow' would show a person the same question twice in a row; use 'exclude' or 'reuse'"
            )
        return rule

    @property
    @abstractmethod
    def parameter(self) -> float:
        """The method's one parameter, as ``make_discrete_strategy`` takes it."""

    @property
    @abstractmethod
    def parameters(self) -> dict[str, float]:
        """The method's parameter under its own name, as stored with each episode."""


class EvoiCondition(ConditionBase):
    """Ours: ask the pair of highest expected value of information when it exceeds ``c`` (Eq. 3, prose reading)."""

    method: Literal["evoi"]
    c: NonNegativeFloat = Field(description="EVOI threshold c (same units as Q).")

    @property
    def parameter(self) -> float:
        return self.c

    @property
    def parameters(self) -> dict[str, float]:
        return {"c": self.c}


class UncertaintyCondition(ConditionBase):
    """Baseline: ask the top two actions when the posterior variance of the best action's Q exceeds a threshold."""

    method: Literal["uncertainty"]
    threshold: NonNegativeFloat = Field(description="Posterior-variance threshold (units of Q squared).")

    @property
    def parameter(self) -> float:
        return self.threshold

    @property
    def parameters(self) -> dict[str, float]:
        return {"threshold": self.threshold}


class RandomCondition(ConditionBase):
    """Baseline: with probability ``p`` at each decision, ask the top two actions."""

    method: Literal["random"]
    p: float = Field(ge=0.0, le=1.0, description="Query probability per decision.")

    @property
    def parameter(self) -> float:
        return self.p

    @property
    def parameters(self) -> dict[str, float]:
        return {"p": self.p}


Condition = Annotated[EvoiCondition | UncertaintyCondition | RandomCondition, Field(discriminator="method")]


# ---- episodes, order, entry -------------------------------------------------------------------------------


class EpisodePlan(ProtocolModel):
    per_condition: int = Field(ge=1, le=50, description="Episodes in each condition's block.")
    duration_s: float = Field(gt=0, le=600, description="Length of one episode [s] (simulated time).")
    seeds: list[NonNegativeInt] = Field(
        description="Seeds of the block's episodes in order; the same scenarios in every condition by default."
    )
    countdown_s: NonNegativeFloat = Field(5.0, le=30, description="Countdown shown before each episode [s].")
    order: ScenarioOrder = Field(
        "fixed",
        description=(
            "Order in which a block drives its seeds. fixed: as listed, in every block (drive position and scenario"
            " are then the same thing); shuffled: a seeded permutation per participant and block; latin_square: rows"
            " of a Williams balanced Latin square, balanced across participants, so every scenario is driven at"
            " every position equally often (and, for an even number of seeds, follows every other equally often)."
        ),
    )
    order_seed: NonNegativeInt = Field(
        0, description="Seed of the shuffled order (with the participant's entry number and the block's condition)."
    )
    safety_filter_steps: int = Field(
        0,
        ge=0,
        le=5,
        description=(
            "Policy steps the robot's safety filter looks ahead before it executes an action, in every condition"
            " alike: it executes the best action by expected Q that does not crash within them (0: off, the paper's"
            " robot). It never changes what is asked or learnt; docs/driving.md says why and what it costs."
        ),
    )


class Counterbalancing(ProtocolModel):
    scheme: Literal["all_orders", "latin_square"] = Field(
        "all_orders",
        description="all_orders: every permutation of the conditions; latin_square: a Williams balanced Latin square.",
    )
    release_inactive_after_s: float = Field(
        1800.0, gt=0, description="A participant inactive this long is a drop-out and frees their order's slot [s]."
    )


class Entry(ProtocolModel):
    prolific: bool = Field(True, description="Accept study links with PROLIFIC_PID, STUDY_ID and SESSION_ID.")
    prolific_study_id: str | None = Field(None, description="If set, STUDY_ID must equal it.")
    links: bool = Field(True, description="Accept one-time link codes generated by the researcher.")
    anonymous: bool = Field(False, description="Let anyone with the study link in without an id (demos).")


# ---- pages ------------------------------------------------------------------------------------------------


class Consent(ProtocolModel):
    title: ShortText = "Consent"
    text: LongText
    agree_label: ShortText = "I agree to take part"
    decline_label: ShortText = "I do not agree"
    declined_message: LongText = "You chose not to take part. You can close this window."


class InfoPage(ProtocolModel):
    title: ShortText
    text: LongText


class ItemBase(ProtocolModel):
    id: Identifier = Field(description="Stable name of the item; one stored answer row per item.")
    text: ShortText
    required: bool = True

    @field_validator("id")
    @classmethod
    def _not_reserved(cls, value: str) -> str:
        if value == ATTENTION_CHECK_ITEM_ID:
            raise ValueError(f"item id {ATTENTION_CHECK_ITEM_ID!r} is reserved for the attention check")
        return value


class LikertItem(ItemBase):
    kind: Literal["likert"]
    points: int = Field(7, ge=2, le=11, description="Number of points; answers are 1..points.")
    min_label: ShortText = "Strongly disagree"
    max_label: ShortText = "Strongly agree"


class ChoiceOption(ProtocolModel):
    value: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]{1,40}$")]
    label: ShortText


class ChoiceItem(ItemBase):
    kind: Literal["choice"]
    options: list[ChoiceOption] = Field(min_length=2, max_length=30)

    @field_validator("options")
    @classmethod
    def _unique_values(cls, options: list[ChoiceOption]) -> list[ChoiceOption]:
        values = [option.value for option in options]
        duplicates = sorted({value for value in values if values.count(value) > 1})
        if duplicates:
            raise ValueError(f"option values must be unique; repeated: {', '.join(duplicates)}")
        return options


class NumberItem(ItemBase):
    kind: Literal["number"]
    min: float
    max: float
    integer: bool = False
    unit: str | None = Field(None, max_length=20, description="Unit shown beside the field, e.g. 'm/s'.")

    @model_validator(mode="after")
    def _ordered_range(self) -> NumberItem:
        if not self.min < self.max:
            raise ValueError(f"min ({self.min}) must be below max ({self.max})")
        return self


class TextItem(ItemBase):
    kind: Literal["text"]
    max_length: int = Field(500, ge=1, le=5000, description="Longest accepted answer [characters].")


SurveyItem = Annotated[LikertItem | ChoiceItem | NumberItem | TextItem, Field(discriminator="kind")]


class Survey(ProtocolModel):
    title: ShortText
    intro: str = Field("", max_length=5000)
    items: list[SurveyItem] = Field(min_length=1, max_length=60)

    @field_validator("items")
    @classmethod
    def _unique_ids(cls, items: list[SurveyItem]) -> list[SurveyItem]:
        ids = [item.id for item in items]
        duplicates = sorted({item_id for item_id in ids if ids.count(item_id) > 1})
        if duplicates:
            raise ValueError(f"item ids must be unique within a survey; repeated: {', '.join(duplicates)}")
        return items


class AttentionCheck(ProtocolModel):
    text: ShortText = Field(description="A Likert statement that tells the participant which point to pick.")
    points: int = Field(7, ge=2, le=11)
    expected: int = Field(ge=1, description="The point a reading participant picks (1..points).")
    after_block: int | None = Field(
        None, ge=1, description="Add it to this block's survey (1-based); default: to the final survey."
    )

    @model_validator(mode="after")
    def _expected_in_range(self) -> AttentionCheck:
        if self.expected > self.points:
            raise ValueError(f"expected ({self.expected}) must lie in 1..{self.points}")
        return self


class Practice(ProtocolModel):
    duration_s: float = Field(20.0, gt=0, le=600, description="Length of the practice episode [s].")
    seed: NonNegativeInt = Field(0, description="Seed of the practice scenario (keep it apart from the study's).")
    condition: Condition = Field(description="How the practice car asks; its data are stored but flagged practice.")
    title: ShortText = "Practice drive"
    text: LongText = "This drive is for practice: get to know the view and how to answer the car's questions."


class QueryTimeout(ProtocolModel):
    timeout_s: PositiveFloat | None = Field(
        None, description="How long an open question waits for an answer [s]; none: wait (the paper's behaviour)."
    )
    on_timeout: Literal["act", "abandon_episode"] = Field(
        "act", description="act: record a timeout and let the car act on its current belief; abandon_episode: stop."
    )


class Hypotheses(ProtocolModel):
    """The robot's hypothesis library: N tasks drawn from the task prior, the same in every condition and episode."""

    count: int = Field(100, ge=2, le=5000, description="Number of task hypotheses N the belief ranges over.")
    seed: NonNegativeInt = Field(0, description="Seed of the draw from the task prior (stored with each episode).")


class Completion(ProtocolModel):
    message: LongText = "Thank you for taking part."
    code: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]{1,64}$")] | None = Field(
        None, description="Completion code shown at the end (e.g. Prolific's)."
    )
    redirect_url: HttpUrl | None = Field(None, description="Where the browser goes at the end (e.g. Prolific's).")


class ScreenedOut(ProtocolModel):
    """What a participant who fails the screening sees, and where a Prolific participant goes from there."""

    title: ShortText = "Sorry, this study cannot run here"
    message: LongText = (
        "This study needs a faster connection or a different device than the one you are using, so it cannot"
        " continue. Thank you for your time."
    )
    prolific_redirect_url: HttpUrl | None = Field(
        None,
        description=(
            "Where a Prolific participant who fails goes (Prolific's completion URL of a screened-out path, e.g."
            " https://app.prolific.com/submissions/complete?cc=CODE); none: they are asked to return the study on"
            " Prolific."
        ),
    )


class Screening(ProtocolModel):
    """The connection and device check a participant passes after consent, before anything is driven.

    The browser measures the round trip and the throughput against this server (its ping and download routes)
    and reports them with its viewport and whether it has only a touch screen; the server compares them with
    these thresholds. A participant who fails is screened out: stored with the figures, shown ``screened_out``,
    and no longer holding a counterbalancing slot. The defaults are SHARPIE's (1 Mbit/s, 200 ms).
    """

    min_throughput_mbit_s: float = Field(
        1.0, gt=0, le=10_000, description="Least download throughput measured against the server [Mbit/s]."
    )
    max_round_trip_ms: float = Field(
        200.0, gt=0, le=60_000, description="Most median round trip of the check's pings [ms]."
    )
    min_viewport_width_px: int = Field(
        360, ge=1, le=20_000, description="Narrowest browser viewport (CSS pixels) that may take part [px]."
    )
    min_viewport_height_px: int = Field(
        480, ge=1, le=20_000, description="Lowest browser viewport (CSS pixels) that may take part [px]."
    )
    allow_touch_only: bool = Field(
        False,
        description="Let devices with only a touch screen (no mouse or trackpad: phones, tablets) take part.",
    )
    title: ShortText = "Checking your connection"
    text: LongText = (
        "Before the drives start we check that your connection and screen can show them smoothly. This takes a"
        " few seconds."
    )
    screened_out: ScreenedOut = ScreenedOut()


# ---- the protocol -----------------------------------------------------------------------------------------


class Protocol(ProtocolModel):
    """A whole within-subject study: every participant does one block per condition, in a counterbalanced order."""

    schema_version: Literal[1] = 1
    slug: Slug = Field(description="URL name of the study: participants enter at /s/<slug>.")
    title: ShortText
    description: str = Field("", max_length=5000, description="For researchers; not shown to participants.")
    environment: Literal["highway"] = Field("highway", description="Task environment the episodes run in.")
    conditions: list[Condition] = Field(min_length=1, max_length=MAX_CONDITIONS)
    episodes: EpisodePlan
    counterbalancing: Counterbalancing = Counterbalancing()
    entry: Entry = Entry()
    block_label: ShortText = Field(
        "Car {letter}", description="What participants call block k: {letter} is A, B, ...; {number} is 1, 2, ..."
    )
    consent: Consent
    instructions: list[InfoPage] = Field(default_factory=list, max_length=20)
    pre_survey: Survey | None = None
    block_survey: Survey = Field(description="Asked after each block (the paper's five 7-point Likert items).")
    final_survey: Survey | None = None
    attention_check: AttentionCheck | None = None
    practice: Practice | None = None
    query_timeout: QueryTimeout = QueryTimeout()
    hypotheses: Hypotheses = Hypotheses()
    completion: Completion = Completion()
    screening: Screening | None = Field(
        None, description="A connection and device check after consent (none: no check, everyone may take part)."
    )

    @model_validator(mode="after")
    def _consistent(self) -> Protocol:
        problems: list[tuple[tuple[str | int, ...], str]] = []
        ids = [condition.id for condition in self.conditions]
        for index, condition_id in enumerate(ids):
            if condition_id in ids[:index]:
                problems.append((("conditions", index, "id"), f"condition id {condition_id!r} is used twice"))
        if len(self.episodes.seeds) != self.episodes.per_condition:
            problems.append(
                (
                    ("episodes", "seeds"),
                    f"{len(self.episodes.seeds)} seeds for {self.episodes.per_condition} episodes per condition",
                )
            )
        for index, condition in enumerate(self.conditions):
            if condition.seeds is not None and len(condition.seeds) != self.episodes.per_condition:
                problems.append(
                    (
                        ("conditions", index, "seeds"),
                        f"{len(condition.seeds)} seeds for {self.episodes.per_condition} episodes per condition",
                    )
                )
        if "order_seed" in self.episodes.model_fields_set and self.episodes.order != "shuffled":
            problems.append(
                (("episodes", "order_seed"), f"order_seed seeds a shuffled order; this order is {self.episodes.order}")
            )
        check = self.attention_check
        if check is not None and check.after_block is not None and check.after_block > len(self.conditions):
            problems.append(
                (
                    ("attention_check", "after_block"),
                    f"after_block {check.after_block} but the study has {len(self.conditions)} blocks",
                )
            )
        if self.final_survey is None and check is not None and check.after_block is None:
            problems.append((("attention_check",), "the attention check goes in the final survey, which is missing"))
        fields = {name for _, name, _, _ in string.Formatter().parse(self.block_label) if name is not None}
        if not fields <= {"letter", "number"} or not fields:
            problems.append((("block_label",), "block_label must contain {letter} or {number} and nothing else in {}"))
        if not (self.entry.prolific or self.entry.links or self.entry.anonymous):
            problems.append((("entry",), "no way in: enable prolific, links or anonymous entry"))
        if problems:
            raise SemanticProblemsError(problems)
        return self

    def seeds_for(self, condition_index: int) -> list[int]:
        """Seeds of the episodes of one condition's block, in order."""
        own = self.conditions[condition_index].seeds
        return list(own) if own is not None else list(self.episodes.seeds)

    def scenario_design_rows(self) -> int:
        """Rows of the scenario-order design over which participants' keys are balanced (1: nothing to balance)."""
        return design_rows(self.episodes.per_condition, self.episodes.order)

    def scenario_order_for(self, condition_index: int, participant_key: int) -> tuple[int, ...]:
        """The scenario indices (into :meth:`seeds_for`) of a participant's block of one condition, by position.

        ``participant_key`` is the participant's ``scenario_order_index`` (:mod:`backend.envs.scenarios`).
        """
        order = self.episodes.order
        rng = None
        if order == "shuffled":
            rng = shuffle_generator(self.episodes.order_seed, participant_key, condition_index)
        return scenario_order(self.episodes.per_condition, order, participant_key, condition_index, rng)

    def label_for_block(self, block_index: int) -> str:
        """What participants see for the block at 0-based position ``block_index`` (e.g. "Car B")."""
        return self.block_label.format(letter=string.ascii_uppercase[block_index], number=block_index + 1)

    def driving_time_s(self) -> float:
        """Total simulated driving time of one participant, practice and countdowns included [s]."""
        per_episode = self.episodes.duration_s + self.episodes.countdown_s
        total = per_episode * self.episodes.per_condition * len(self.conditions)
        if self.practice is not None:
            total += self.practice.duration_s + self.episodes.countdown_s
        return total
