"""The random streams of one evaluation episode, shared by every sweep so that each draws them one way."""

from __future__ import annotations

import numpy as np


def episode_streams(seed: int, episode: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent (task, expert, strategy) generators of one episode, from ``SeedSequence([seed, episode])``.

    The task stream also draws what else the episode's world needs (the driving traffic, the pushing start).
    """
    task_seq, expert_seq, strategy_seq = np.random.SeedSequence([seed, episode]).spawn(3)
    return np.random.default_rng(task_seq), np.random.default_rng(expert_seq), np.random.default_rng(strategy_seq)
