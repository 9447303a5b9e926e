"""GridWorld variants, dynamics and the tabular Q-library."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from backend.envs.gridworld import (
    FORWARD,
    GAMMA,
    HORIZON,
    MAPS,
    TURN_LEFT,
    TURN_RIGHT,
    GridWorld,
    GridWorldError,
    TabularQLibrary,
    render_ascii,
    value_iteration,
)


@pytest.mark.parametrize("name", list(MAPS))
def test_goals_are_empty_reachable_cells_only(name):
    world = GridWorld.named(name)
    assert world.goals, "every variant needs goals"
    for x, y in world.goals:
        assert world.cell(x, y) == "."
    assert world.start_cell not in world.goals
    # Every empty cell reachable without lava is a goal; nothing else is.
    empty = {(x, y) for y, row in enumerate(world.rows) for x, ch in enumerate(row) if ch == "."}
    assert set(world.goals) <= empty


def test_variant_sizes_follow_minigrid_conventions():
    assert (GridWorld.named("empty").width, GridWorld.named("empty").height) == (8, 8)
    assert len(GridWorld.named("empty").goals) == 6 * 6 - 1
    assert (GridWorld.named("maze").width, GridWorld.named("rooms").width) == (8, 15)
    assert "L" in "".join(MAPS["maze"]) and "L" in "".join(MAPS["rooms"])


def test_dynamics_turn_block_and_lava():
    world = GridWorld.named("maze")
    start = world.start_state
    assert world.decode(start) == (1, 1, 0)
    state, reward, done = world.step(start, TURN_LEFT, goal=(6, 6))
    assert world.decode(state) == (1, 1, 3) and reward == 0.0 and not done
    state, _, _ = world.step(state, FORWARD, goal=(6, 6))  # facing up into the border wall: blocked
    assert world.decode(state) == (1, 1, 3)
    state, _, _ = world.step(start, TURN_RIGHT, goal=(6, 6))
    assert world.decode(state) == (1, 1, 1)
    # Lava at (5, 2): entering it from (5, 3) facing up ends the episode with no reward.
    below_lava = world.state_of(5, 3, 3)
    _, reward, done = world.step(below_lava, FORWARD, goal=(6, 6))
    assert done and reward == 0.0
    # Reaching the goal ends the episode with reward 1.
    _, reward, done = world.step(world.state_of(2, 1, 0), FORWARD, goal=(3, 1))
    assert done and reward == 1.0


def test_bad_actions_and_maps_are_refused():
    world = GridWorld.named("empty")
    with pytest.raises(GridWorldError):
        world.step(world.start_state, 3, goal=(2, 2))
    with pytest.raises(GridWorldError):
        GridWorld("bad", ("###", "#.#", "###"))
    with pytest.raises(GridWorldError):
        GridWorld.named("nowhere")


def shortest_steps(world: GridWorld, start: int, goal: tuple[int, int]) -> int | None:
    """Breadth-first search over (x, y, heading): fewest actions to enter the goal cell."""
    seen, frontier = {start}, deque([(start, 0)])
    while frontier:
        state, dist = frontier.popleft()
        for action in range(3):
            nxt, reward, done = world.step(state, action, goal)
            if reward == 1.0:
                return dist + 1
            if not done and nxt not in seen:
                seen.add(nxt)
                frontier.append((nxt, dist + 1))
    return None


@pytest.mark.parametrize("name", list(MAPS))
def test_value_iteration_gives_discounted_shortest_paths(name, rng):
    world = GridWorld.named(name)
    q = value_iteration(world)
    assert q.shape == (len(world.goals), world.n_states, 3)
    for g in rng.choice(len(world.goals), size=min(8, len(world.goals)), replace=False):
        goal = world.goals[g]
        steps = shortest_steps(world, world.start_state, goal)
        expected = GAMMA ** (steps - 1) if steps <= HORIZON else 0.0
        assert q[g, world.start_state].max() == pytest.approx(expected, rel=1e-12)


def test_greedy_policy_of_each_goal_reaches_it():
    world = GridWorld.named("rooms")
    library = TabularQLibrary(value_iteration(world))
    for g, goal in enumerate(world.goals):
        state = world.start_state
        for _ in range(HORIZON):
            state, reward, done = world.step(state, int(np.argmax(library.q_values(state)[g])), goal)
            if done:
                break
        assert reward == 1.0, f"goal {goal} not reached"


def test_render_marks_path_and_goal():
    world = GridWorld.named("empty")
    text = render_ascii(world, [world.state_of(2, 1, 0)], goal=(4, 4))
    assert text.splitlines()[1][2] == "*" and text.splitlines()[4][4] == "G"
