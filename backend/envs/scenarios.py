"""The order in which a block's scenarios (traffic seeds) are driven, as a pure function.

A within-subject block drives the same few scenarios one after another. Driven in the listed order in every
block (``fixed``, the paper's protocol), a drive's position in its block and its scenario are the same
thing, so a learning effect over the block (the belief carried from drive to drive) cannot be told apart
from a scenario that is simply easier. ``shuffled`` draws a seeded permutation per participant and block;
``latin_square`` takes the rows of a Williams balanced Latin square: over a full cycle of rows every
scenario is driven at every position equally often, and for an even number of scenarios every scenario
follows every other equally often (for an odd number the design has twice as many rows, and so both).

This lives beside the envs, not in the study server, because the offline simulations (the calibration's
block simulation in ``analysis``) must drive exactly the orders a study's participants drive, and the
analysis may not import the server. Like everything here it is numpy only; randomness comes in as a
seeded ``numpy.random.Generator``.

How the study server calls it, so that a simulation can match participant ``k`` (0-based, in the order of
entry) and the block of condition ``c`` (the condition's 0-based index in the protocol, whatever position
the block has in the participant's condition order):

- ``latin_square``: ``scenario_order(n, "latin_square", participant=k, condition=c)``. The server gives each
  new participant the least-taken row of the design (completed and active participants, drop-outs
  released), which is row ``k mod len(williams_square(n))`` while nobody drops out; the row index and ``k``
  give the same orders.
- ``shuffled``: ``scenario_order(n, "shuffled", participant=k, condition=c, rng=shuffle_generator(s, k, c))``
  with ``s`` the protocol's ``episodes.order_seed`` and ``k`` the participant's entry number in the study.
- ``fixed``: ``scenario_order(n, "fixed", participant=k, condition=c)`` is ``(0, 1, ..., n - 1)``.

The result lists scenario indices by position: the drive at position ``p`` uses ``seeds[order[p]]``
(:func:`ordered_seeds`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, get_args

import numpy as np

ScenarioOrder = Literal["fixed", "shuffled", "latin_square"]
SCENARIO_ORDERS: tuple[str, ...] = get_args(ScenarioOrder)


def williams_square(n: int) -> list[tuple[int, ...]]:
    """Rows of a Williams design: every element in every position equally often, and every element follows
    every other equally often (first-order carry-over balance). n rows for even n, 2n for odd n.

    The study server counterbalances condition orders with the same design.
    """
    if n < 1:
        raise ValueError("a design needs at least one element")
    first = [0]
    low, high = 1, n - 1
    for position in range(1, n):
        if position % 2:
            first.append(low)
            low += 1
        else:
            first.append(high)
            high -= 1
    rows = [tuple((value + shift) % n for value in first) for shift in range(n)]
    if n % 2:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


def design_rows(n_scenarios: int, scheme: ScenarioOrder) -> int:
    """How many rows a scheme's design has, i.e. how many participant keys the server balances over: the
    Latin square's rows; 1 for ``fixed`` and ``shuffled``, which balance nothing."""
    return len(williams_square(n_scenarios)) if scheme == "latin_square" else 1


def shuffle_generator(order_seed: int, participant: int, condition: int) -> np.random.Generator:
    """The generator of one block's shuffled order: one independent stream per (study seed, participant,
    condition), so a participant's orders do not depend on who else entered or in which order blocks ran."""
    for name, value in (("order_seed", order_seed), ("participant", participant), ("condition", condition)):
        if value < 0:
            raise ValueError(f"{name} must be non-negative, got {value}")
    return np.random.default_rng(np.random.SeedSequence([order_seed, participant, condition]))


def scenario_order(
    n_scenarios: int,
    scheme: ScenarioOrder,
    participant: int,
    condition: int,
    rng: np.random.Generator | None = None,
) -> tuple[int, ...]:
    """The scenario indices of one block by position (module docstring).

    :param n_scenarios: scenarios (seeds) in the block.
    :param scheme: ``fixed``, ``shuffled`` or ``latin_square``.
    :param participant: the participant's key: their Latin-square row (or entry number: the same orders);
        ignored by ``fixed`` and, given ``rng``, by ``shuffled``.
    :param condition: the block's condition (0-based in the protocol); a participant's blocks take
        consecutive rows of the square, so for every condition the rows are balanced across participants by
        themselves, whatever the condition order.
    :param rng: the block's generator (:func:`shuffle_generator`); required by ``shuffled`` only.
    """
    if n_scenarios < 1:
        raise ValueError("a block needs at least one scenario")
    if participant < 0 or condition < 0:
        raise ValueError(f"participant and condition must be non-negative, got {participant} and {condition}")
    if scheme == "fixed":
        return tuple(range(n_scenarios))
    if scheme == "shuffled":
        if rng is None:
            raise ValueError("a shuffled order needs the block's generator (shuffle_generator)")
        return tuple(int(index) for index in rng.permutation(n_scenarios))
    if scheme == "latin_square":
        rows = williams_square(n_scenarios)
        return rows[(participant + condition) % len(rows)]
    raise ValueError(f"unknown scenario order {scheme!r}; expected one of {', '.join(SCENARIO_ORDERS)}")


def ordered_seeds(
    seeds: Sequence[int],
    scheme: ScenarioOrder,
    participant: int,
    condition: int,
    rng: np.random.Generator | None = None,
) -> list[int]:
    """The block's seeds in the order they are driven: ``seeds[order[p]]`` at position ``p``."""
    order = scenario_order(len(seeds), scheme, participant, condition, rng)
    return [int(seeds[index]) for index in order]
