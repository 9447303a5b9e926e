"""Simulated participants that take part in a study through the running server's HTTP and WebSocket API.

Modules: ``persona`` (stated preferences and their task), ``choice`` (the utility of a query option's
outcome, which a teacher answers by), ``likert`` (the synthetic Likert model), ``client`` and ``stream``
(the typed HTTP client and the episode stream), ``bot`` (one participant), ``run`` (``interject bots``).
They never import the server: like a browser, they only talk to it.
"""

from analysis.bots.bot import Bot, BotResult, BotSettings
from analysis.bots.choice import Outcome, outcome_utility
from analysis.bots.likert import EpisodeLog, latent_scores, likert_answer, rate_block
from analysis.bots.persona import Persona, draw_persona
from analysis.bots.run import run_bots, summary_lines

__all__ = [
    "Bot",
    "BotResult",
    "BotSettings",
    "EpisodeLog",
    "Outcome",
    "Persona",
    "draw_persona",
    "latent_scores",
    "likert_answer",
    "outcome_utility",
    "rate_block",
    "run_bots",
    "summary_lines",
]
