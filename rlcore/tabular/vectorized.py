"""Array kernels of the batched mode: N streams, model sampling, action choice, Q columns.

Everything here is written with elementwise NumPy operations and 1-D ``take`` over arrays
of length N (N seeds): on short rows, a reduction along an axis of length A costs ten
elementwise operations, and fancy indexing of 2-D rows five ``take`` calls. Each kernel
repeats the arithmetic of its single-run counterpart exactly (same operations, same order),
which is what makes a batched seed bit-identical to its single run.
"""

from __future__ import annotations

import numpy as np

from rlcore.mdp import TabularMDP
from rlcore.tabular.simulator import TabularSimulator

__all__ = ["ModelArrays", "QTables", "SeedStreams", "choose", "greedy"]


class SeedStreams:
    """N uniform streams (one generator each), buffered; each stream has its own position."""

    def __init__(self, rngs: list[np.random.Generator], block: int = 1024) -> None:
        self.rngs, self.block = rngs, block
        self.buffer = np.stack([rng.random(block) for rng in rngs])
        self.flat = self.buffer.reshape(-1)
        self.offsets = np.arange(len(rngs), dtype=np.int64) * block
        self.pointer = np.zeros(len(rngs), dtype=np.int64)
        self.headroom = block  # takes that cannot exhaust any stream's block

    def take(self, mask: np.ndarray | None = None) -> np.ndarray:
        """The next uniform of every stream; only streams in ``mask`` (all if None) advance."""
        values = self.flat.take(self.offsets + self.pointer)
        if mask is None:
            self.pointer += 1
        else:
            self.pointer += mask
        self.headroom -= 1
        if self.headroom <= 0:
            self._refill()
        return values

    def _refill(self) -> None:
        for index in np.flatnonzero(self.pointer >= self.block):
            self.buffer[index] = self.rngs[index].random(self.block)
            self.pointer[index] = 0
        self.headroom = self.block - int(self.pointer.max())


class ModelArrays:
    """The model as TabularEnv samples it, one row of numbers per (s, a) row s * A + a."""

    def __init__(self, mdp: TabularMDP, max_episode_steps: int | None) -> None:
        from rlcore.envs import TabularEnv

        simulator = TabularSimulator(TabularEnv(mdp, max_episode_steps=max_episode_steps))
        indptr = np.asarray(simulator.indptr, dtype=np.int64)
        cumulative = np.asarray(simulator.cumulative)
        low, width = indptr[:-1], np.diff(indptr)
        last = low + width - 1  # a row's last entry: high - 1
        # thresholds j: the row's j-th cumulative probability, +inf past its end, so that
        # bisect_right(cumulative, u, low, high) = low + #(thresholds <= u).
        thresholds = [
            np.where(j < width, cumulative[np.minimum(low + j, cumulative.size - 1)], np.inf)
            for j in range(int(width.max()))
        ]
        total = cumulative[np.maximum(last, 0)]
        # One take per step fetches a row's numbers (indices are exact in float64).
        self.row_data = np.stack([total, low, last, width > 1, *thresholds], axis=1)
        next_states = np.asarray(simulator.next_states, dtype=np.float64)
        self.entry_data = np.stack([next_states, np.asarray(simulator.entry_rewards)], axis=1)
        self.terminal = mdp.terminal.copy()
        self.initial_cumulative = np.cumsum(mdp.initial)
        self.max_episode_steps = max_episode_steps
        self.num_states, self.num_actions = mdp.num_states, mdp.num_actions

    def reset_states(self, uniforms: np.ndarray) -> np.ndarray:
        """TabularEnv.reset's inversion of the start distribution."""
        u = uniforms * self.initial_cumulative[-1]
        states = np.searchsorted(self.initial_cumulative, u, side="right")
        return np.minimum(states, self.num_states - 1)

    def sample(self, rows: np.ndarray, streams: SeedStreams) -> tuple[np.ndarray, np.ndarray]:
        """Next states and rewards: TabularEnv.step's draw and reward, for N rows at once."""
        data = self.row_data.take(rows, axis=0)
        u = streams.take(data[:, 3].astype(np.int64)) * data[:, 0]
        count = (data[:, 4] <= u).astype(np.int64)
        for column in range(5, data.shape[1]):
            count += data[:, column] <= u
        positions = np.minimum(data[:, 1].astype(np.int64) + count, data[:, 2].astype(np.int64))
        entries = self.entry_data.take(positions, axis=0)
        return entries[:, 0].astype(np.int64), entries[:, 1].copy()


class QTables:
    """N Q-tables in one array: row ``n * S + s`` of :attr:`table` is Q_n(s, .)."""

    def __init__(self, num_seeds: int, num_states: int, num_actions: int, q_init: float) -> None:
        self.table = np.full((num_seeds * num_states, num_actions), float(q_init))
        self.flat = self.table.reshape(-1)
        self.shape = (num_seeds, num_states, num_actions)

    def rows(self, rows: np.ndarray) -> list[np.ndarray]:
        """Q(s, a) for N rows n * S + s, as one (strided) array per action."""
        block = self.table.take(rows, axis=0)
        return [block[:, action] for action in range(block.shape[1])]

    def tables(self) -> np.ndarray:
        """The tables as (N, S, A)."""
        return self.table.reshape(self.shape).copy()


def greedy(columns: list[np.ndarray], uniforms: np.ndarray) -> tuple[np.ndarray, ...]:
    """Greedy actions, ties broken by ``uniforms`` as greedy_choice does; with best, ties, count.

    The chosen tie is the k-th with k = floor(uniform * number_of_ties).
    """
    best = columns[0]
    for column in columns[1:]:
        best = np.maximum(best, column)
    ties = [column == best for column in columns]
    count = ties[0].astype(np.int64)
    for tie in ties[1:]:
        count += tie
    rank = (uniforms * count).astype(np.int64)
    action = np.zeros(best.size, dtype=np.int64)
    seen = np.zeros(best.size, dtype=np.int64)
    for index, tie in enumerate(ties):
        if index:
            action = np.where(tie & (seen == rank), index, action)
        seen += tie
    return action, best, ties, count  # type: ignore[return-value]


def choose(
    columns: list[np.ndarray], epsilon: float, u_explore: np.ndarray, u_action: np.ndarray
) -> np.ndarray:
    """Epsilon-greedy actions from two uniforms each, as exploration.choose does."""
    action = greedy(columns, u_action)[0]
    if epsilon <= 0.0:
        return action
    random_action = (u_action * len(columns)).astype(np.int64)
    return np.where(u_explore < epsilon, random_action, action)
