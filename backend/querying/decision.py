"""What a strategy returns at a decision point: act, or ask a pair, with the scores behind the choice."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np


class DecisionKind(StrEnum):
    """Whether the robot acts now or asks the person first."""

    ACT = "act"
    QUERY = "query"


@dataclass(frozen=True)
class Decision:
    """One decision of a strategy, with everything needed to log and audit it.

    :param kind: act or query.
    :param action: the action to execute (an index for discrete actions, a vector for continuous ones);
        for a query, the action the robot would take if it did not ask.
    :param pair: the two options of the query (indices, or two vectors), ``None`` when acting.
    :param value: the statistic compared with the strategy's threshold (best EVOI, posterior variance,
        or the uniform draw of the Random baseline).
    :param scores: the score of every candidate (the (A, A) EVOI matrix, the per-action variance, the
        per-action expected Q, or the per-sampled-pair EVOI), so each decision can be audited.
    :param option_q: Q-values of the two options under every hypothesis (N, 2), for the belief update.
    :param candidates: for continuous strategies, the sampled candidate pairs (M, 2, d).
    """

    kind: DecisionKind
    action: Any
    pair: tuple[Any, Any] | None = None
    value: float = 0.0
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    option_q: np.ndarray | None = None
    candidates: np.ndarray | None = None

    @property
    def is_query(self) -> bool:
        """True when the robot asks before acting."""
        return self.kind is DecisionKind.QUERY

    @property
    def query_pair(self) -> tuple[Any, Any]:
        """The two options asked; a decision that acts has none (ValueError)."""
        if self.pair is None:
            raise ValueError("a decision that acts asks no pair")
        return self.pair

    @property
    def query_option_q(self) -> np.ndarray:
        """Both options' Q under every hypothesis (N, 2); a decision that acts has none (ValueError)."""
        if self.option_q is None:
            raise ValueError("a decision that acts has no options")
        return self.option_q
