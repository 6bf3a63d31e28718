"""The estimated model of section 13.3: transition counts, Laplace's estimate, mean rewards.

From experience (s, a, r, s') the learner counts #(s, a, s') and #(s, a) = sum_s' #(s, a, s')
and estimates

- T-hat(s, a, s') = (#(s, a, s') + c) / (#(s, a) + c |S|), Laplace's rule of succession for
  c = 1 (uniform 1/|S| before any data), the additive (Lidstone) form for other c >= 0;
- R-hat(s, a) = the mean of the rewards observed after (s, a): exactly the observed reward
  when rewards are deterministic, the sample mean when they are noisy.

Counts are held per visited pair as a dictionary of successors, so a model of 10^5 states
never allocates S x A x S numbers; small models also keep the dense (S, A, S) array.

>>> counts = TransitionCounts(num_states=5, num_actions=1)
>>> for next_state in [0, 0, 1, 2, 3]:  # outcome 0 in 2 of 5 samples (40 percent)
...     counts.observe(0, 0, reward=1.0, next_state=next_state)
>>> round(float(laplace_estimate(counts.counts)[0, 0, 0]), 3)  # (2 + 1) / (5 + 5)
0.3
>>> float(laplace_estimate(counts.counts)[1, 0, 0])  # no data: uniform 1 / |S|
0.2
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from rlcore.mdp import TabularMDP
from rlcore.model_based.estimate import laplace_estimate
from rlcore.validation import check_discrete, check_integer, check_number

__all__ = ["DENSE_COUNT_LIMIT", "TransitionCounts", "laplace_estimate"]

#: Largest S * A * S for which TransitionCounts also keeps the dense (S, A, S) count array.
DENSE_COUNT_LIMIT = 1_000_000


class TransitionCounts:
    """Counts #(s, a, s'), visits #(s, a) and mean rewards from observed transitions.

    Args:
        num_states: S.
        num_actions: A.
        dense: keep the dense (S, A, S) count array as well as the per-pair dictionaries;
            default: when S * A * S <= :data:`DENSE_COUNT_LIMIT`.

    Shapes: :attr:`counts` (S, A, S), :attr:`visits` (S, A), :meth:`reward_estimate` (S, A),
    :meth:`count_matrix` (S * A, S) sparse with row s * A + a.

    """

    def __init__(self, num_states: int, num_actions: int, *, dense: bool | None = None) -> None:
        self.num_states = check_integer(num_states, "num_states", minimum=1)
        self.num_actions = check_integer(num_actions, "num_actions", minimum=1)
        self._state_space = gym.spaces.Discrete(self.num_states)
        self._action_space = gym.spaces.Discrete(self.num_actions)
        entries = self.num_states**2 * self.num_actions
        self.dense = entries <= DENSE_COUNT_LIMIT if dense is None else bool(dense)
        self._dense_counts = (
            np.zeros((self.num_states, self.num_actions, self.num_states), dtype=np.int64)
            if self.dense
            else None
        )
        self._visits = np.zeros((self.num_states, self.num_actions), dtype=np.int64)
        self._reward_means = np.zeros((self.num_states, self.num_actions))
        self._terminal = np.zeros(self.num_states, dtype=bool)
        # Which pairs changed when (for EstimatedMDP): the number of the latest observation
        # of each pair (row s * A + a; 0 for none), and the observations so far.
        self._observed_at = np.zeros(self.num_states * self.num_actions, dtype=np.int64)
        self._observations = 0
        self._successors: dict[int, dict[int, int]] = {}
        self._predecessors: dict[int, set[int]] = {}
        # The nonzero counts as growing COO arrays in first-seen order, so that building
        # the sparse model costs no Python loop: entry i is (rows[i], next_states[i]).
        self._entry_of: dict[int, int] = {}
        self._entry_rows = np.zeros(64, dtype=np.int64)
        self._entry_next_states = np.zeros(64, dtype=np.int64)
        self._entry_counts = np.zeros(64, dtype=np.int64)
        self._num_entries = 0

    # -- observing ----------------------------------------------------------------------
    def observe(
        self, state: int, action: int, reward: float, next_state: int, *, terminated: bool = False
    ) -> None:
        """Count one transition (s, a, r, s'); ``terminated`` marks s' as terminal.

        The reward mean is kept incrementally, R-hat <- R-hat + (r - R-hat) / #(s, a), which
        reproduces a deterministic reward exactly.
        """
        state = check_discrete(state, self._state_space, "state")
        next_state = check_discrete(next_state, self._state_space, "next_state")
        action = check_discrete(action, self._action_space, "action")
        reward = check_number(float(reward), "reward")
        row = state * self.num_actions + action
        successors = self._successors.setdefault(row, {})
        if next_state not in successors:
            self._predecessors.setdefault(next_state, set()).add(row)
            self._add_entry(row, next_state, 1)
        else:
            self._entry_counts[self._entry_of[row * self.num_states + next_state]] += 1
        successors[next_state] = successors.get(next_state, 0) + 1
        if self._dense_counts is not None:
            self._dense_counts[state, action, next_state] += 1
        visits = int(self._visits[state, action]) + 1
        self._visits[state, action] = visits
        mean = float(self._reward_means[state, action])
        self._reward_means[state, action] = mean + (reward - mean) / visits
        if terminated:
            self._terminal[next_state] = True
        self._observations += 1
        self._observed_at[row] = self._observations

    def _add_entry(self, row: int, next_state: int, count: int) -> None:
        """Append a new nonzero count, doubling the COO arrays when full."""
        if self._num_entries == self._entry_rows.size:
            for name in ("_entry_rows", "_entry_next_states", "_entry_counts"):
                old = getattr(self, name)
                grown = np.zeros(2 * old.size, dtype=np.int64)
                grown[: old.size] = old
                setattr(self, name, grown)
        index = self._num_entries
        self._entry_of[row * self.num_states + next_state] = index
        self._entry_rows[index] = row
        self._entry_next_states[index] = next_state
        self._entry_counts[index] = count
        self._num_entries = index + 1

    # -- what was counted ---------------------------------------------------------------
    @property
    def counts(self) -> np.ndarray:
        """#(s, a, s'), shape (S, A, S) (a copy; refused for models too large to densify)."""
        if self._dense_counts is not None:
            return self._dense_counts.copy()
        entries = self.num_states**2 * self.num_actions
        if entries > 50 * DENSE_COUNT_LIMIT:
            raise ValueError(
                f"counts of {self.num_states} states would need {entries} dense entries; "
                "use count_matrix()"
            )
        return (
            self.count_matrix()
            .toarray()
            .reshape(self.num_states, self.num_actions, self.num_states)
        )

    @property
    def visits(self) -> np.ndarray:
        """#(s, a), shape (S, A) (a copy)."""
        return self._visits.copy()

    def visit_count(self, state: int, action: int) -> int:
        """#(s, a) of one pair."""
        return int(self._visits[state, action])

    def reward_mean(self, state: int, action: int) -> float:
        """R-hat(s, a) of one visited pair (0 before any visit)."""
        return float(self._reward_means[state, action])

    def is_terminal(self, state: int) -> bool:
        """Whether an observed transition terminated in ``state``."""
        return bool(self._terminal[state])

    def terminal_mask_of(self, states: np.ndarray) -> np.ndarray:
        """Whether each of ``states`` was observed to be terminal (bool array)."""
        return self._terminal[states]

    @property
    def terminal(self) -> np.ndarray:
        """Bool mask (S,) of the states that some observed transition terminated in."""
        return self._terminal.copy()

    @property
    def num_observations(self) -> int:
        """The number of transitions observed."""
        return self._observations

    @property
    def num_pairs(self) -> int:
        """S * A, the number of pairs (rows s * A + a)."""
        return self.num_states * self.num_actions

    def pairs_observed_since(self, count: int) -> np.ndarray:
        """The pairs (rows s * A + a, sorted) observed after the first ``count`` observations.

        After :meth:`from_arrays`, every visited pair counts as observed at the latest
        observation (the order of the saved ones is not kept).
        """
        return np.flatnonzero(self._observed_at > count)

    def visits_of(self, pairs: np.ndarray) -> np.ndarray:
        """#(s, a) of the pairs ``pairs`` (rows s * A + a), int array."""
        return self._visits.ravel()[pairs]

    def reward_means_of(self, pairs: np.ndarray) -> np.ndarray:
        """R-hat(s, a) of the pairs ``pairs`` (rows s * A + a; 0 where unvisited)."""
        return self._reward_means.ravel()[pairs]

    def count_matrix(self) -> sp.csr_matrix:
        """#(s, a, s') as a sparse (S * A, S) matrix with row s * A + a."""
        rows, columns, values = self._triplets()
        shape = (self.num_states * self.num_actions, self.num_states)
        return sp.csr_matrix((values, (rows, columns)), shape=shape)

    def _triplets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, next_states, counts) of the nonzero counts, in first-seen order (copies)."""
        size = self._num_entries
        return (
            self._entry_rows[:size].copy(),
            self._entry_next_states[:size].copy(),
            self._entry_counts[:size].astype(np.float64),
        )

    def successors(self, state: int, action: int) -> tuple[np.ndarray, np.ndarray]:
        """The observed next states of (s, a) and their counts (two int arrays, maybe empty)."""
        successors = self._successors.get(int(state) * self.num_actions + int(action), {})
        return (
            np.fromiter(successors.keys(), dtype=np.int64, count=len(successors)),
            np.fromiter(successors.values(), dtype=np.int64, count=len(successors)),
        )

    def successor_counts(self, state: int, action: int) -> Mapping[int, int]:
        """{s': #(s, a, s')} of one pair, read-only (empty when unvisited)."""
        return MappingProxyType(self._successors.get(state * self.num_actions + action, {}))

    def predecessors(self, state: int) -> Iterator[tuple[int, int]]:
        """The pairs (s-bar, a-bar) observed to lead to ``state``, in sorted order."""
        for row in sorted(self._predecessors.get(int(state), ())):
            yield divmod(row, self.num_actions)

    # -- estimates ----------------------------------------------------------------------
    def reward_estimate(self, *, default: float = 0.0) -> np.ndarray:
        """R-hat(s, a), shape (S, A): the mean observed reward; ``default`` where unvisited.

        The mean equals the observed reward when rewards are deterministic. The default 0
        is neutral; an optimistic ``default`` (R-max) makes unvisited pairs attractive.
        """
        default = check_number(default, "default")
        return np.where(self._visits > 0, self._reward_means, default)

    def transition_estimate(self, *, smoothing: float = 1.0) -> np.ndarray:
        """T-hat of :func:`laplace_estimate` on these counts, shape (S, A, S)."""
        return laplace_estimate(self.counts, smoothing=smoothing)

    def to_mdp(
        self,
        gamma: float,
        *,
        smoothing: float = 1.0,
        default_reward: float = 0.0,
        unknown: Any = None,
        unknown_reward: float | None = None,
        terminal: Any = None,
        initial: Any = None,
    ) -> TabularMDP:
        """Return the estimated MDP (T-hat, R-hat, gamma), validated by TabularMDP.

        With dense counts T-hat is :func:`laplace_estimate` (``smoothing`` c). Sparse counts
        (models too large for S x A x S numbers) need ``smoothing=0``: a visited pair gets
        its maximum-likelihood row #(s, a, s') / #(s, a), and an unvisited one a self-loop,
        so the model stays sparse.

        Args:
            gamma: the discount of the returned MDP.
            smoothing: the pseudo-count c of :func:`laplace_estimate`.
            default_reward: R-hat of unvisited pairs.
            unknown: optional bool mask (S, A) of pairs modelled as a self-loop paying
                ``unknown_reward`` (default ``default_reward``). With
                ``unknown_reward = R_max`` this is the R-max construction (Brafman and
                Tennenholtz, 2002): such a pair is worth R_max / (1 - gamma), the most
                any pair can be worth, until it is known.
            terminal: terminal mask (S,); default: the states observed to terminate.
            initial: start distribution or state of the MDP (TabularMDP's default: 0).

        """
        smoothing = check_number(smoothing, "smoothing", low=0.0)
        unknown_mask = self._unknown_mask(unknown)
        rewards = self.reward_estimate(default=default_reward)
        loop_reward = check_number(
            default_reward if unknown_reward is None else unknown_reward, "unknown_reward"
        )
        if self._dense_counts is not None:
            transitions: Any = laplace_estimate(self._dense_counts, smoothing=smoothing)
            states, actions = np.nonzero(unknown_mask)
            transitions[states, actions, :] = 0.0
            transitions[states, actions, states] = 1.0
        else:
            if smoothing != 0.0:
                raise ValueError(
                    f"smoothing={smoothing!r} would give every row of this {self.num_states}-"
                    "state model S entries; with sparse counts use smoothing=0 (maximum "
                    "likelihood, unvisited pairs self-loop) or TransitionCounts(..., dense=True)"
                )
            unknown_mask = unknown_mask | (self._visits == 0)
            transitions = self._sparse_estimate(unknown_mask)
        rewards[unknown_mask] = float(loop_reward)
        return TabularMDP(
            transitions,
            rewards,
            gamma,
            terminal=self._terminal.copy() if terminal is None else terminal,
            initial=initial,
        )

    def _unknown_mask(self, unknown: Any) -> np.ndarray:
        shape = (self.num_states, self.num_actions)
        if unknown is None:
            return np.zeros(shape, dtype=bool)
        mask = np.asarray(unknown)
        if mask.dtype != np.bool_ or mask.shape != shape:
            raise ValueError(
                f"unknown must be a bool mask of shape {shape}; got dtype {mask.dtype} and "
                f"shape {mask.shape}"
            )
        return mask

    def _sparse_estimate(self, self_loops: np.ndarray) -> sp.csr_matrix:
        """T-hat as CSR (S * A, S): maximum likelihood, self-loops on ``self_loops`` pairs."""
        rows, columns, values = self._triplets()
        keep = ~self_loops.ravel()[rows]
        rows, columns = rows[keep], columns[keep]
        values = values[keep] / self._visits.ravel()[rows]
        loops = np.flatnonzero(self_loops.ravel())
        shape = (self.num_states * self.num_actions, self.num_states)
        all_rows = np.concatenate([rows, loops])
        all_columns = np.concatenate([columns, loops // self.num_actions])
        all_values = np.concatenate([values, np.ones(loops.size)])
        return sp.csr_matrix((all_values, (all_rows, all_columns)), shape=shape)

    # -- saving -------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The counts as flat arrays for a checkpoint (first-seen order, so resuming is exact)."""
        rows, columns, values = self._triplets()
        return {
            "count_rows": rows,
            "count_next_states": columns,
            "count_values": values.astype(np.int64),
            "reward_means": self._reward_means.copy(),
            "terminal": self._terminal.copy(),
        }

    @classmethod
    def from_arrays(
        cls, num_states: int, num_actions: int, arrays: dict[str, np.ndarray], *, dense: bool | None
    ) -> TransitionCounts:
        """Rebuild what :meth:`to_arrays` saved (successor order included).

        Every index and count is checked against ``num_states`` and ``num_actions`` (the
        caller's sizes, never the file's): a ValueError names the first bad entry.
        """
        counts = cls(num_states, num_actions, dense=dense)
        checks = (
            ("count_rows", 0, num_states * num_actions),
            ("count_next_states", 0, num_states),
            ("count_values", 1, None),
        )
        for name, low, high in checks:
            values = np.asarray(arrays[name])
            if values.ndim != 1 or values.dtype.kind not in "iu":
                raise ValueError(f"{name} must be a 1-d integer array; got {values.dtype} "
                                 f"{values.shape}")
            bad = (values < low) | (values >= high) if high is not None else values < low
            if bad.any():
                raise ValueError(f"{name} holds {values[bad][0]}, outside [{low}, {high})")
        shapes = (("reward_means", (num_states, num_actions)), ("terminal", (num_states,)))
        for name, shape in shapes:
            if np.shape(arrays[name]) != shape:
                raise ValueError(f"{name} has shape {np.shape(arrays[name])}; expected {shape}")
        for row, next_state, value in zip(
            arrays["count_rows"].tolist(),
            arrays["count_next_states"].tolist(),
            arrays["count_values"].tolist(),
            strict=True,
        ):
            counts._successors.setdefault(row, {})[next_state] = value
            counts._predecessors.setdefault(next_state, set()).add(row)
            counts._add_entry(row, next_state, value)
            state, action = divmod(row, num_actions)
            counts._visits[state, action] += value
            if counts._dense_counts is not None:
                counts._dense_counts[state, action, next_state] = value
        counts._reward_means[:] = arrays["reward_means"]
        counts._terminal[:] = arrays["terminal"].astype(bool)
        counts._observations = int(counts._visits.sum())
        counts._observed_at[counts._visits.ravel() > 0] = counts._observations
        return counts
