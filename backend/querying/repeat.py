"""What the robot does when its next decision at the same state is a pair it has just had answered.

After each answer the robot decides again at the same state (paper Sec. III-A). Under the Boltzmann
model the same pair can then still have the highest EVOI, and the original prototype answered that by
silently reusing the previous answer and applying its likelihood a second time, which double-counts one
piece of evidence.

The rule we use by default, ``exclude``: a person's answer to a pair at a state does not change when the
same pair is asked again a moment later, so a repeated pair carries no new information and its true value
of information is zero. Pairs already answered at the current state are therefore removed from the
candidates until the robot acts (the state changes); the robot asks a different pair if one is still worth
asking, and otherwise acts. A person is never shown the same pair twice at the same state.

``allow`` (the formula as written, asking again) and ``reuse`` (the original's behaviour) exist for
simulation studies that compare against them; ``allow`` would show people the same question twice in a
row and is refused by the study server.
"""

from __future__ import annotations

from enum import StrEnum


class RepeatRule(StrEnum):
    """How repeated questions at the same state are handled."""

    EXCLUDE = "exclude"
    ALLOW = "allow"
    REUSE = "reuse"
