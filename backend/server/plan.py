"""A participant's plan: the sequence of pages the protocol and their condition order give.

consent, the screening (when the protocol has one), instructions, pre-survey, practice, then per block its
episodes and its survey, the final survey, and the completion page. The plan is a pure function of (protocol,
order), so it is never stored: the participant's ``page_index`` says how far along it they are. Page ids are
stable names (``block-2-episode-3``) that the browser and the stored answers share.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

from backend.server.db.models import SurveyKind
from backend.server.protocol import ATTENTION_CHECK_ITEM_ID, LikertItem, Protocol, Survey, SurveyItem


class PageKind(enum.StrEnum):
    CONSENT = "consent"
    SCREENING = "screening"
    INSTRUCTIONS = "instructions"
    SURVEY = "survey"
    EPISODE = "episode"
    COMPLETE = "complete"


@dataclass(frozen=True)
class Page:
    """One step of the plan; ``condition_index`` is internal and never leaves the server."""

    id: str
    kind: PageKind
    survey: SurveyKind | None = None
    block_index: int | None = None
    episode_index: int | None = None
    condition_index: int | None = None
    instructions_index: int | None = None
    is_practice: bool = False


def build_plan(protocol: Protocol, order: Sequence[int]) -> list[Page]:
    """Every page of a participant whose blocks run the conditions ``order`` (0-based indices)."""
    pages = [Page("consent", PageKind.CONSENT)]
    if protocol.screening is not None:  # right after consent: nobody answers anything before being screened
        pages.append(Page("screening", PageKind.SCREENING))
    pages += [
        Page(f"instructions-{index + 1}", PageKind.INSTRUCTIONS, instructions_index=index)
        for index in range(len(protocol.instructions))
    ]
    if protocol.pre_survey is not None:
        pages.append(Page("pre-survey", PageKind.SURVEY, survey=SurveyKind.PRE))
    if protocol.practice is not None:
        pages.append(Page("practice", PageKind.EPISODE, episode_index=0, is_practice=True))
    for block_index, condition_index in enumerate(order):
        for episode_index in range(protocol.episodes.per_condition):
            pages.append(
                Page(
                    f"block-{block_index + 1}-episode-{episode_index + 1}",
                    PageKind.EPISODE,
                    block_index=block_index,
                    episode_index=episode_index,
                    condition_index=condition_index,
                )
            )
        pages.append(
            Page(
                f"block-{block_index + 1}-survey",
                PageKind.SURVEY,
                survey=SurveyKind.BLOCK,
                block_index=block_index,
                condition_index=condition_index,
            )
        )
    if protocol.final_survey is not None:
        pages.append(Page("final-survey", PageKind.SURVEY, survey=SurveyKind.FINAL))
    pages.append(Page("complete", PageKind.COMPLETE))
    return pages


def _attention_item(protocol: Protocol) -> LikertItem:
    check = protocol.attention_check
    if check is None:
        raise ValueError("the protocol has no attention check")
    # Built without validation: its id is the reserved one that protocol items may not take.
    return LikertItem.model_construct(
        id=ATTENTION_CHECK_ITEM_ID,
        kind="likert",
        text=check.text,
        required=True,
        points=check.points,
        min_label="Strongly disagree",
        max_label="Strongly agree",
    )


def has_attention_check(protocol: Protocol, page: Page) -> bool:
    """Whether this survey page carries the attention check."""
    check = protocol.attention_check
    if check is None or page.kind is not PageKind.SURVEY:
        return False
    if check.after_block is None:
        return page.survey is SurveyKind.FINAL
    return page.survey is SurveyKind.BLOCK and page.block_index == check.after_block - 1


def survey_of(protocol: Protocol, page: Page) -> Survey:
    """The protocol's survey section a survey page shows."""
    survey = None
    if page.survey is SurveyKind.PRE:
        survey = protocol.pre_survey
    elif page.survey is SurveyKind.BLOCK:
        survey = protocol.block_survey
    elif page.survey is SurveyKind.FINAL:
        survey = protocol.final_survey
    if survey is None:
        raise ValueError(f"page {page.id!r} is not a survey page")
    return survey


def survey_items(protocol: Protocol, page: Page) -> list[SurveyItem]:
    """The items of a survey page, the attention check placed mid-way where it belongs."""
    items: list[SurveyItem] = list(survey_of(protocol, page).items)
    if has_attention_check(protocol, page):
        items.insert((len(items) + 1) // 2, _attention_item(protocol))
    return items
