"""The paper's GridWorld experiments (appendix A): Empty 8x8, Maze 8x8 and Rooms 15x15.

MiniGrid conventions (the paper builds on BabyAI): sizes include the border wall, so Empty 8x8 has a 6x6
interior; the agent starts in the top-left interior cell facing right; actions are turn left, turn right and
move forward; walls block; moving into lava ends the episode with reward 0; moving onto the goal ends it with
reward 1. The hidden task omega is the goal cell, uniform over the empty cells reachable from the start
without entering lava, excluding the start cell (the original sampler's precedence bug also put goals on
walls and lava; here that cannot happen by construction).

The Q-library is tabular value iteration over all goals at once: ``Q[g, s, a]`` after 50 Bellman backups
with gamma = 0.99, the optimal Q with a 50-step horizon, used at every step of a 50-step episode.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np

TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
ACTION_NAMES = ("turn left", "turn right", "move forward")
#: (dx, dy) for the four headings: right, down, left, up (turning right is +1).
HEADINGS = ((1, 0), (0, 1), (-1, 0), (0, -1))

GAMMA = 0.99
HORIZON = 50

#: '#' wall, 'L' lava, '.' empty, 'S' start (empty, the agent faces right).
MAPS: dict[str, tuple[str, ...]] = {
    "empty": (
        "########",
        "#S.....#",
        "#......#",
        "#......#",
        "#......#",
        "#......#",
        "#......#",
        "########",
    ),
    "maze": (
        "########",
        "#S..#..#",
        "#.#.#L.#",
        "#.#....#",
        "#.##L#.#",
        "#....#.#",
        "#L#....#",
        "########",
    ),
    "rooms": (
        "###############",
        "#S.....#......#",
        "#......#......#",
        "#..L...#...L..#",
        "#......#......#",
        "#.............#",
        "#......#......#",
        "####.#####.####",
        "#......#......#",
        "#..L...#......#",
        "#......#...L..#",
        "#.............#",
        "#......#......#",
        "#......#......#",
        "###############",
    ),
}


class GridWorldError(ValueError):
    """A GridWorld map or argument is malformed."""


@dataclass(frozen=True)
class GridWorld:
    """A deterministic GridWorld; states are integers ``(y * width + x) * 4 + heading``."""

    name: str
    rows: tuple[str, ...]

    def __post_init__(self) -> None:
        widths = {len(row) for row in self.rows}
        if len(widths) != 1:
            raise GridWorldError(f"map {self.name!r} has rows of different widths {sorted(widths)}")
        if sum(row.count("S") for row in self.rows) != 1:
            raise GridWorldError(f"map {self.name!r} needs exactly one start cell 'S'")
        if set("".join(self.rows)) - set("#L.S"):
            raise GridWorldError(f"map {self.name!r} has characters other than '#', 'L', '.', 'S'")

    @classmethod
    def named(cls, name: str) -> GridWorld:
        """One of the paper's variants: ``empty``, ``maze`` or ``rooms``."""
        if name not in MAPS:
            raise GridWorldError(f"unknown GridWorld {name!r}; choose from {', '.join(MAPS)}")
        return cls(name, MAPS[name])

    @property
    def width(self) -> int:
        return len(self.rows[0])

    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def n_states(self) -> int:
        return self.width * self.height * 4

    n_actions: int = 3

    def cell(self, x: int, y: int) -> str:
        return self.rows[y][x]

    @cached_property
    def start_cell(self) -> tuple[int, int]:
        for y, row in enumerate(self.rows):
            if "S" in row:
                return row.index("S"), y
        raise GridWorldError("no start cell")  # unreachable: checked in __post_init__

    @property
    def start_state(self) -> int:
        x, y = self.start_cell
        return self.state_of(x, y, 0)

    def state_of(self, x: int, y: int, heading: int) -> int:
        return (y * self.width + x) * 4 + heading

    def decode(self, state: int) -> tuple[int, int, int]:
        """(x, y, heading) of a state."""
        cell, heading = divmod(int(state), 4)
        y, x = divmod(cell, self.width)
        return x, y, heading

    @cached_property
    def goals(self) -> tuple[tuple[int, int], ...]:
        """Valid goal cells: empty, reachable from the start without entering lava, not the start."""
        start = self.start_cell
        seen = {start}
        frontier = deque([start])
        while frontier:
            x, y = frontier.popleft()
            for dx, dy in HEADINGS:
                nx, ny = x + dx, y + dy
                if (nx, ny) not in seen and self.cell(nx, ny) in ".S":
                    seen.add((nx, ny))
                    frontier.append((nx, ny))
        return tuple(sorted((c for c in seen if c != start), key=lambda c: (c[1], c[0])))

    @cached_property
    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(next_state[S, A], next_cell[S, A], lava[S, A]): goal-independent deterministic dynamics."""
        next_state = np.zeros((self.n_states, self.n_actions), dtype=np.int64)
        next_cell = np.zeros((self.n_states, self.n_actions), dtype=np.int64)
        lava = np.zeros((self.n_states, self.n_actions), dtype=bool)
        for state in range(self.n_states):
            x, y, heading = self.decode(state)
            for action in range(self.n_actions):
                nx, ny, nh = x, y, heading
                if action == TURN_LEFT:
                    nh = (heading - 1) % 4
                elif action == TURN_RIGHT:
                    nh = (heading + 1) % 4
                else:
                    dx, dy = HEADINGS[heading]
                    tx, ty = x + dx, y + dy
                    if 0 <= tx < self.width and 0 <= ty < self.height and self.cell(tx, ty) != "#":
                        nx, ny = tx, ty
                        lava[state, action] = self.cell(tx, ty) == "L"
                next_state[state, action] = self.state_of(nx, ny, nh)
                next_cell[state, action] = ny * self.width + nx
        return next_state, next_cell, lava

    def step(self, state: int, action: int, goal: tuple[int, int]) -> tuple[int, float, bool]:
        """Apply ``action``: (next state, reward, terminated)."""
        if action not in (TURN_LEFT, TURN_RIGHT, FORWARD):
            raise GridWorldError(f"action must be 0, 1 or 2, got {action!r}")
        next_state, next_cell, lava = self.transitions
        target = int(next_cell[state, action])
        reached = target == goal[1] * self.width + goal[0]
        return int(next_state[state, action]), float(reached), bool(reached or lava[state, action])


def value_iteration(world: GridWorld, gamma: float = GAMMA, horizon: int = HORIZON) -> np.ndarray:
    """Q[G, S, A] for every goal of ``world.goals``: ``horizon`` Bellman backups from zero, all goals at once."""
    next_state, next_cell, lava = world.transitions
    goal_cells = np.array([y * world.width + x for x, y in world.goals])
    reward = (next_cell[None, :, :] == goal_cells[:, None, None]).astype(float)
    continues = gamma * (1.0 - np.maximum(reward, lava[None, :, :]))
    values = np.zeros((len(goal_cells), world.n_states))
    q = reward.copy()
    for _ in range(horizon):
        q = reward + continues * values[:, next_state]
        values = q.max(axis=2)
    return q


class TabularQLibrary:
    """A :class:`backend.agent.HypothesisLibrary` over tabular Q[N, S, A]: one hypothesis per goal."""

    def __init__(self, q: np.ndarray) -> None:
        if q.ndim != 3:
            raise GridWorldError(f"a tabular library needs Q[N, S, A], got shape {q.shape}")
        self.q = q

    @property
    def n_hypotheses(self) -> int:
        return self.q.shape[0]

    def q_values(self, obs: int) -> np.ndarray:
        """Q[N, A] at state ``obs``."""
        return self.q[:, int(obs), :]


def render_ascii(world: GridWorld, path: list[int] | None = None, goal: tuple[int, int] | None = None) -> str:
    """The map as text, with the visited cells of ``path`` as '*' and the goal as 'G'."""
    grid = [list(row) for row in world.rows]
    for state in path or []:
        x, y, _ = world.decode(state)
        if grid[y][x] == ".":
            grid[y][x] = "*"
    if goal is not None:
        grid[goal[1]][goal[0]] = "G"
    return "\n".join("".join(row) for row in grid)
