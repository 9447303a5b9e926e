"""The order of a block's scenarios: fixed is the listed order, shuffled is a reproducible permutation per
(participant, condition), and the Latin square balances positions (and, by Williams, carry-over) over a
full cycle of participants for every condition by itself."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.envs.scenarios import (
    design_rows,
    ordered_seeds,
    scenario_order,
    shuffle_generator,
    williams_square,
)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_square_balances_positions_and_carry_over(n: int):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(row) == list(range(n)) for row in rows)
    repeats = len(rows) // n
    for position in range(n):
        assert Counter(row[position] for row in rows) == dict.fromkeys(range(n), repeats)
    pairs = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert len(set(pairs.values())) == 1


@settings(max_examples=50, deadline=None)
@given(n=st.integers(1, 12), participant=st.integers(0, 10_000), condition=st.integers(0, 5))
def test_fixed_is_the_listed_order(n: int, participant: int, condition: int):
    assert scenario_order(n, "fixed", participant, condition) == tuple(range(n))


@settings(max_examples=50, deadline=None)
@given(
    n=st.integers(1, 12),
    order_seed=st.integers(0, 2**32 - 1),
    participant=st.integers(0, 10_000),
    condition=st.integers(0, 5),
)
def test_shuffled_is_a_permutation_reproducible_from_its_key(n: int, order_seed: int, participant: int, condition: int):
    first = scenario_order(n, "shuffled", participant, condition, shuffle_generator(order_seed, participant, condition))
    again = scenario_order(n, "shuffled", participant, condition, shuffle_generator(order_seed, participant, condition))
    assert sorted(first) == list(range(n))
    assert first == again


def test_shuffled_orders_differ_between_participants_and_blocks():
    """Each key gets its own stream: over many keys every order of 4 scenarios turns up, about equally often."""
    orders = Counter(
        scenario_order(4, "shuffled", k, c, shuffle_generator(0, k, c)) for k in range(600) for c in range(4)
    )
    assert len(orders) == 24  # every permutation of 4
    assert max(orders.values()) < 2 * min(orders.values())
    by_participant = [scenario_order(5, "shuffled", k, 0, shuffle_generator(0, k, 0)) for k in range(20)]
    by_condition = [scenario_order(5, "shuffled", 0, c, shuffle_generator(0, 0, c)) for c in range(20)]
    by_seed = [scenario_order(5, "shuffled", 0, 0, shuffle_generator(s, 0, 0)) for s in range(20)]
    assert all(len(set(orders)) > 10 for orders in (by_participant, by_condition, by_seed))


def test_a_shuffled_order_needs_its_generator():
    with pytest.raises(ValueError, match="generator"):
        scenario_order(3, "shuffled", 0, 0)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_the_latin_square_balances_every_condition_over_a_cycle_of_participants(n: int):
    """Over participants 0 .. R - 1 (R rows), every condition sees every scenario at every position R / n
    times, and every scenario directly after every other equally often."""
    rows = design_rows(n, "latin_square")
    assert rows == len(williams_square(n))
    for condition in range(4):
        orders = [scenario_order(n, "latin_square", k, condition) for k in range(rows)]
        assert sorted(orders) == sorted(williams_square(n))  # each row once
        for position in range(n):
            assert Counter(order[position] for order in orders) == dict.fromkeys(range(n), rows // n)
        follows = Counter((order[p], order[p + 1]) for order in orders for p in range(n - 1))
        assert set(follows) == {(a, b) for a in range(n) for b in range(n) if a != b}
        assert len(set(follows.values())) == 1


def test_a_participants_blocks_take_different_rows_and_keys_repeat_with_the_design():
    rows = design_rows(5, "latin_square")
    for k in range(rows):
        blocks = [scenario_order(5, "latin_square", k, c) for c in range(3)]
        assert len(set(blocks)) == 3
        assert all(scenario_order(5, "latin_square", k + rows, c) == blocks[c] for c in range(3))


def test_ordered_seeds_index_the_protocols_seeds():
    seeds = [11, 22, 33, 44]
    assert ordered_seeds(seeds, "fixed", 3, 1) == seeds
    order = scenario_order(4, "latin_square", 3, 1)
    assert ordered_seeds(seeds, "latin_square", 3, 1) == [seeds[i] for i in order]
    assert order != (0, 1, 2, 3)
    shuffled = ordered_seeds(seeds, "shuffled", 0, 0, shuffle_generator(9, 0, 0))
    assert sorted(shuffled) == seeds


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="at least one scenario"):
        scenario_order(0, "fixed", 0, 0)
    with pytest.raises(ValueError, match="non-negative"):
        scenario_order(3, "latin_square", -1, 0)
    with pytest.raises(ValueError, match="unknown scenario order"):
        scenario_order(3, "random", 0, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="non-negative"):
        shuffle_generator(0, 0, -1)
    assert design_rows(5, "fixed") == design_rows(5, "shuffled") == 1
    assert isinstance(shuffle_generator(0, 1, 2), np.random.Generator)
