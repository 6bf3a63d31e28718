"""Grid worlds: walls, slippery moves, goal and pit cells; sparse, up to 1000 x 1000.

State ``row * width + col``; actions 0 left, 1 down, 2 right, 3 up (FrozenLake's order).
A move succeeds with probability ``1 - slip`` and otherwise goes to one of the two
perpendicular directions (``slip / 2`` each); moving into a wall or off the grid stays put.
Goal and pit cells are terminal. Wall cells are kept as unreachable terminal states, so
that state indices stay ``row * width + col``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from rlcore.envs.tabular import TabularEnv
from rlcore.mdp import TabularMDP

__all__ = ["ARROWS", "GridWorldEnv", "grid_world_mdp", "open_grid_layout"]

#: One arrow per action, in action order (left, down, right, up).
ARROWS = ("<", "v", ">", "^")
_MOVES = np.array([(0, -1), (1, 0), (0, 1), (-1, 0)])
_PERPENDICULAR = ((1, 3), (0, 2), (1, 3), (0, 2))
_CELLS = {".", "#", "S", "G", "P"}

#: A 4 x 4 example: start top-left, goal bottom-right, one wall, one pit.
DEFAULT_LAYOUT = ("S...", ".#.P", "....", "P..G")


def open_grid_layout(height: int, width: int) -> tuple[str, ...]:
    """An open grid: start at the top-left corner, goal at the bottom-right corner."""
    if height < 1 or width < 1 or height * width < 2:
        raise ValueError(f"a grid needs at least 2 cells; got {height} x {width}")
    rows = ["." * width for _ in range(height)]
    rows[0] = "S" + rows[0][1:]
    rows[-1] = rows[-1][:-1] + "G"
    return tuple(rows)


def _parse(layout: Sequence[str]) -> np.ndarray:
    """The layout as a (height, width) array of one-byte cell codes, validated."""
    if isinstance(layout, str) or not layout:
        raise ValueError(f"layout must be a non-empty sequence of row strings; got {layout!r}")
    width = len(layout[0])
    for row_index, row in enumerate(layout):
        if len(row) != width:
            raise ValueError(f"layout row {row_index} has length {len(row)}; expected {width}")
    text = "".join(layout)
    unknown = set(text) - _CELLS
    if unknown:
        row_index = next(i for i, row in enumerate(layout) if set(row) & unknown)
        raise ValueError(
            f"layout row {row_index} has unknown cells {sorted(unknown)}; use . # S G P"
        )
    grid = np.frombuffer(text.encode("ascii"), dtype="S1").reshape(len(layout), width)
    if int((grid == b"S").sum()) > 1:
        raise ValueError("layout has more than one start cell 'S'")
    return grid


def _moves(grid: np.ndarray, slip: float) -> tuple[np.ndarray, np.ndarray]:
    """Successors and probabilities, shape (S * 4, k): k = 1 without slip, else 3."""
    height, width = grid.shape
    num_states = height * width
    walls = grid.ravel() == b"#"
    states = np.arange(num_states)
    rows, cols = np.divmod(states, width)
    outcomes = [(0, 1.0 - slip)] if slip == 0.0 else [(0, 1.0 - slip), (1, slip / 2), (2, slip / 2)]
    successors = np.empty((num_states, 4, len(outcomes)), dtype=np.int32)
    probabilities = np.empty((num_states, 4, len(outcomes)))
    for action in range(4):
        directions = (action, *_PERPENDICULAR[action])
        for slot, (which, probability) in enumerate(outcomes):
            move_rows, move_cols = _MOVES[directions[which]]
            target = np.clip(rows + move_rows, 0, height - 1) * width + np.clip(
                cols + move_cols, 0, width - 1
            )
            successors[:, action, slot] = np.where(walls[target], states, target)
            probabilities[:, action, slot] = probability
    return successors.reshape(num_states * 4, -1), probabilities.reshape(num_states * 4, -1)


def grid_world_mdp(
    layout: Sequence[str] = DEFAULT_LAYOUT,
    *,
    slip: float = 0.0,
    step_reward: float = 0.0,
    goal_reward: float = 1.0,
    pit_reward: float = -1.0,
    gamma: float = 0.99,
) -> TabularMDP:
    """Build a grid world's TabularMDP (sparse transitions) from a layout of strings.

    Cells: ``.`` free, ``#`` wall, ``S`` start (default: the first free cell), ``G`` goal
    (terminal, entering pays ``goal_reward``), ``P`` pit (terminal, ``pit_reward``).
    Every move pays ``step_reward`` plus the reward of the cell it enters.

    >>> mdp = grid_world_mdp(["S.G"])
    >>> mdp.num_states, mdp.num_actions, mdp.is_sparse
    (3, 4, True)
    """
    if not 0.0 <= slip <= 1.0:
        raise ValueError(f"slip must be in [0, 1]; got {slip!r}")
    grid = _parse(layout)
    num_states = grid.size
    flat = grid.ravel()
    walls, goals, pits = flat == b"#", flat == b"G", flat == b"P"
    successors, probabilities = _moves(grid, slip)
    per_row = successors.shape[1]
    # Each row s * 4 + a holds its k outcomes in order: CSR directly, duplicates merged later.
    matrix = sp.csr_matrix(
        (probabilities.ravel(), successors.ravel(), np.arange(0, successors.size + 1, per_row)),
        shape=(num_states * 4, num_states),
    )
    cell_reward = np.where(goals, goal_reward, np.where(pits, pit_reward, 0.0))
    rewards = step_reward + np.asarray(matrix @ cell_reward).reshape(num_states, 4)
    terminal = walls | goals | pits
    rewards[terminal] = 0.0
    start = np.flatnonzero(flat == b"S")
    initial = int(start[0]) if start.size else int(np.flatnonzero(~terminal)[0])
    return TabularMDP(matrix, rewards, gamma, terminal=terminal, initial=initial)


class GridWorldEnv(TabularEnv):
    """A grid world.

    ## Description
    A maze of free cells, walls, goals and pits, optionally slippery.

    ## Action Space
    ``Discrete(4)``: 0 left, 1 down, 2 right, 3 up.

    ## Observation Space
    ``Discrete(height * width)``: ``row * width + col``.

    ## Starting State
    The ``S`` cell (else the first free cell).

    ## Rewards
    ``step_reward`` each move, plus ``goal_reward`` or ``pit_reward`` on entering those.

    ## Episode End
    Terminated on a goal or pit; truncated by ``max_episode_steps`` (default 100 per cell,
    at most 10,000).

    ## Arguments
    ``layout`` (rows of ``. # S G P``; default a 4 x 4 example), or ``size=(height, width)``
    for an open grid, and ``slip``, ``step_reward``, ``goal_reward``, ``pit_reward``,
    ``gamma``, ``max_episode_steps``.
    """

    def __init__(
        self,
        layout: Sequence[str] | None = None,
        *,
        size: tuple[int, int] | None = None,
        slip: float = 0.0,
        step_reward: float = 0.0,
        goal_reward: float = 1.0,
        pit_reward: float = -1.0,
        gamma: float = 0.99,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if layout is not None and size is not None:
            raise ValueError("give either layout or size, not both")
        if layout is None:
            layout = DEFAULT_LAYOUT if size is None else open_grid_layout(*size)
        self.layout = tuple(layout)
        self.grid_shape = (len(self.layout), len(self.layout[0]))
        mdp = grid_world_mdp(
            self.layout,
            slip=slip,
            step_reward=step_reward,
            goal_reward=goal_reward,
            pit_reward=pit_reward,
            gamma=gamma,
        )
        if max_episode_steps is None:
            max_episode_steps = min(100 * mdp.num_states, 10_000)
        super().__init__(mdp, max_episode_steps=max_episode_steps, render_mode=render_mode)
