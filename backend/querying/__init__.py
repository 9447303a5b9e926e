"""The querying core: beliefs over task hypotheses, the human model, and strategies that decide when to ask.

numpy only: this package never imports gymnasium, torch or FastAPI.
"""

from backend.querying.belief import Belief
from backend.querying.continuous import (
    ActorCriticLibrary,
    ContinuousEVOIStrategy,
    ContinuousRandomStrategy,
    ContinuousStrategy,
    ContinuousUncertaintyStrategy,
    continuous_evoi,
    evaluate_candidates,
    sample_action_pairs,
)
from backend.querying.decision import Decision, DecisionKind
from backend.querying.errors import QueryingError, ShapeError, ValueRangeError
from backend.querying.evoi import evoi_matrix, evoi_reference
from backend.querying.human import ArgmaxHuman, BoltzmannHuman, SimulatedExpert
from backend.querying.repeat import RepeatRule
from backend.querying.strategies import (
    DiscreteStrategy,
    EVOIStrategy,
    RandomStrategy,
    UncertaintyStrategy,
    make_discrete_strategy,
)

__all__ = [
    "ActorCriticLibrary",
    "ArgmaxHuman",
    "Belief",
    "BoltzmannHuman",
    "ContinuousEVOIStrategy",
    "ContinuousRandomStrategy",
    "ContinuousStrategy",
    "ContinuousUncertaintyStrategy",
    "Decision",
    "DecisionKind",
    "DiscreteStrategy",
    "EVOIStrategy",
    "QueryingError",
    "RandomStrategy",
    "RepeatRule",
    "ShapeError",
    "SimulatedExpert",
    "UncertaintyStrategy",
    "ValueRangeError",
    "continuous_evoi",
    "evaluate_candidates",
    "evoi_matrix",
    "evoi_reference",
    "make_discrete_strategy",
    "sample_action_pairs",
]
