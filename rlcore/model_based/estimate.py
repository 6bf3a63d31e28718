"""The estimated MDP of section 13.3: Laplace's estimate, and the model a learner re-plans on.

- :func:`laplace_estimate`: T-hat(s, a, s') = (#(s, a, s') + c) / (#(s, a) + c |S|) from a
  count array (S, A, S).
- :class:`EstimatedMDP`: the :class:`~rlcore.mdp.TabularMDP` that
  :meth:`TransitionCounts.to_mdp <rlcore.model_based.counts.TransitionCounts.to_mdp>` would
  build, kept up to date in place. A step changes the counts of one pair, so rather than
  rebuilding and re-validating the whole model for the next re-plan,
  :meth:`EstimatedMDP.refresh` rewrites only the rows of the pairs observed since its
  previous call (their T-hat and R-hat, or R-max's optimistic self-loop) and the terminal
  mask, and :meth:`TabularMDP.update_rows <rlcore.mdp.TabularMDP.update_rows>` validates
  only those rows. The arrays are the ones a rebuild gives, bit for bit, so the plans are
  too.

>>> from rlcore.model_based import TransitionCounts
>>> counts = TransitionCounts(num_states=3, num_actions=1)
>>> estimate = EstimatedMDP(counts, gamma=0.9, smoothing=0.0)
>>> counts.observe(0, 0, reward=1.0, next_state=1)
>>> estimate.refresh().transitions[0, 0].tolist()  # maximum likelihood after one sample
[0.0, 1.0, 0.0]
>>> counts.observe(0, 0, reward=0.0, next_state=2)
>>> mdp = estimate.refresh()  # the same MDP, its row (0, 0) rewritten in place
>>> mdp.transitions[0, 0].tolist(), float(mdp.rewards[0, 0])
([0.0, 0.5, 0.5], 0.5)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from rlcore.mdp import TabularMDP
from rlcore.validation import check_integer, check_number

if TYPE_CHECKING:
    from rlcore.model_based.counts import TransitionCounts

__all__ = ["REBUILD_FRACTION", "EstimatedMDP", "laplace_estimate"]

#: :meth:`EstimatedMDP.refresh` rebuilds the model when more than this fraction of all pairs
#: (and more than one) changed since its previous call: row by row costs more then, and the
#: arrays are the same either way.
REBUILD_FRACTION = 1 / 32


def laplace_estimate(counts: Any, *, smoothing: float = 1.0) -> np.ndarray:
    """Return T-hat(s, a, s') = (#(s, a, s') + c) / (#(s, a) + c S), shape (S, A, S).

    Laplace's rule of succession (c = ``smoothing`` = 1) as in section 13.3; other c >= 0
    give the additive (Lidstone) estimate, c = 0 the maximum-likelihood one. A pair with no
    data gets the uniform 1 / S for every c (the limit c -> 0 included).

    Args:
        counts: #(s, a, s'), shape (S, A, S), non-negative and finite.
        smoothing: the pseudo-count c added to every outcome.

    >>> counts = np.zeros((5, 1, 5))
    >>> counts[0, 0] = [2, 3, 0, 0, 0]
    >>> laplace_estimate(counts)[0, 0].round(3).tolist()
    [0.3, 0.4, 0.1, 0.1, 0.1]

    """
    smoothing = check_number(smoothing, "smoothing", low=0.0)
    array = np.asarray(counts, dtype=np.float64)
    if array.ndim != 3 or array.shape[0] != array.shape[2] or 0 in array.shape:
        raise ValueError(
            f"counts must have shape (S, A, S) with S, A >= 1; got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)) or not np.all(array >= 0):
        index = tuple(int(i) for i in np.argwhere(~(np.isfinite(array) & (array >= 0)))[0])
        raise ValueError(
            f"counts[{index[0]}, {index[1]}, {index[2]}] = {array[index]} is not a count"
        )
    return _laplace_rows(array, smoothing)


def _laplace_rows(array: np.ndarray, smoothing: float) -> np.ndarray:
    """The estimate along the last axis (s') of float counts: all of T-hat, or some rows."""
    num_states = array.shape[-1]
    totals = array.sum(axis=-1, keepdims=True)
    estimate = (array + smoothing) / np.maximum(totals + smoothing * num_states, 1e-300)
    estimate[np.broadcast_to(totals == 0, array.shape)] = 1.0 / num_states
    return estimate


class EstimatedMDP:
    """The estimated MDP of a :class:`TransitionCounts`, kept up to date in place.

    :meth:`refresh` returns the MDP that ``counts.to_mdp(gamma, smoothing=smoothing,
    default_reward=default_reward, unknown=counts.visits < known_threshold,
    unknown_reward=unknown_reward)`` would build from the counts as they are, the same
    arrays bit for bit. The first call builds it; each later call rewrites, in place, only
    the rows of the pairs observed since the previous call and the terminal mask (rows of
    other pairs cannot have changed), so its cost is that of the rows rewritten, plus, for a
    sparse model whose rows gained a successor, one copy of its nonzeros. When more than
    ``rebuild_fraction`` of all pairs (and more than one) changed it rebuilds instead.

    Args:
        counts: the counts it follows (it keeps a reference and reads them at each refresh).
        gamma, smoothing, default_reward, unknown_reward: as in ``TransitionCounts.to_mdp``.
        known_threshold: R-max's m: pairs visited fewer times are self-loops paying
            ``unknown_reward``; None: no pair is (epsilon-greedy).
        rebuild_fraction: in [0, 1]; see above. None: :data:`REBUILD_FRACTION`.

    The MDP returned is the same object from call to call (until a rebuild): read what you
    need from it before the next refresh.

    """

    def __init__(
        self,
        counts: TransitionCounts,
        gamma: float,
        *,
        smoothing: float = 1.0,
        default_reward: float = 0.0,
        known_threshold: int | None = None,
        unknown_reward: float | None = None,
        rebuild_fraction: float | None = None,
    ) -> None:
        self.counts = counts
        self.gamma = check_number(gamma, "gamma", low=0.0, high=1.0)
        self.smoothing = check_number(smoothing, "smoothing", low=0.0)
        self.default_reward = check_number(default_reward, "default_reward")
        if known_threshold is not None:
            known_threshold = check_integer(known_threshold, "known_threshold", 1)
        self.known_threshold = known_threshold
        self.unknown_reward = (
            None if unknown_reward is None else check_number(unknown_reward, "unknown_reward")
        )
        if rebuild_fraction is not None:
            rebuild_fraction = check_number(rebuild_fraction, "rebuild_fraction", low=0.0, high=1.0)
        self.rebuild_fraction = rebuild_fraction  # None: REBUILD_FRACTION, read at each refresh
        self._mdp: TabularMDP | None = None
        self._seen = 0  # counts.num_observations when the MDP was last brought up to date

    def refresh(self) -> TabularMDP:
        """Bring the estimated MDP up to date with the counts and return it."""
        counts, mdp = self.counts, self._mdp
        pairs = counts.pairs_observed_since(self._seen)
        fraction = REBUILD_FRACTION if self.rebuild_fraction is None else self.rebuild_fraction
        if mdp is None or pairs.size > max(1.0, fraction * counts.num_pairs):
            return self.rebuild()
        terminal = counts.terminal
        new_terminal = None if np.array_equal(terminal, mdp.terminal) else terminal
        if pairs.size or new_terminal is not None:
            transitions, rewards = self._rows(pairs)
            mdp.update_rows(pairs, transitions, rewards, terminal=new_terminal)
        self._seen = counts.num_observations
        return mdp

    def rebuild(self) -> TabularMDP:
        """Build the estimated MDP anew with ``TransitionCounts.to_mdp`` and return it."""
        counts = self.counts
        unknown = None if self.known_threshold is None else counts.visits < self.known_threshold
        self._mdp = counts.to_mdp(
            self.gamma,
            smoothing=self.smoothing,
            default_reward=self.default_reward,
            unknown=unknown,
            unknown_reward=self.unknown_reward,
        )
        self._seen = counts.num_observations
        return self._mdp

    def _rows(self, pairs: np.ndarray) -> tuple[Any, np.ndarray]:
        """T-hat (k, S) and R-hat (k,) of the rows ``pairs`` (s * A + a), as ``to_mdp`` has them.

        Unknown pairs (R-max's, and with sparse counts the unvisited) are self-loops paying
        ``unknown_reward`` (default ``default_reward``); unvisited pairs of a dense model are
        uniform and pay ``default_reward``.
        """
        counts = self.counts
        num_states, num_actions = counts.num_states, counts.num_actions
        states = pairs // num_actions
        visits = counts.visits_of(pairs)
        unknown = visits < (self.known_threshold or 0)
        if not counts.dense:
            unknown |= visits == 0
        rewards = np.where(visits > 0, counts.reward_means_of(pairs), self.default_reward)
        loop_reward = self.default_reward if self.unknown_reward is None else self.unknown_reward
        rewards[unknown] = loop_reward
        if counts.dense:
            rows = np.zeros((pairs.size, num_states))
            for index, pair in enumerate(pairs.tolist()):
                next_states, numbers = counts.successors(*divmod(pair, num_actions))
                rows[index, next_states] = numbers
            rows = _laplace_rows(rows, self.smoothing)
            rows[unknown] = 0.0
            rows[unknown, states[unknown]] = 1.0
            return rows, rewards
        return self._sparse_rows(pairs, visits, unknown), rewards

    def _sparse_rows(
        self, pairs: np.ndarray, visits: np.ndarray, unknown: np.ndarray
    ) -> sp.csr_matrix:
        """Maximum-likelihood rows #(s, a, .) / #(s, a) as CSR, self-loops where ``unknown``."""
        counts = self.counts
        columns, values, lengths = [], [], []
        for pair, visit_count, loop in zip(
            pairs.tolist(), visits.tolist(), unknown.tolist(), strict=True
        ):
            state, action = divmod(pair, counts.num_actions)
            if loop:
                columns.append(np.array([state]))
                values.append(np.ones(1))
            else:
                next_states, numbers = counts.successors(state, action)
                order = np.argsort(next_states)
                columns.append(next_states[order])
                values.append(numbers[order].astype(np.float64) / np.float64(visit_count))
            lengths.append(columns[-1].size)
        indptr = np.concatenate([[0], np.cumsum(lengths)])
        shape = (pairs.size, counts.num_states)
        return sp.csr_matrix((np.concatenate(values), np.concatenate(columns), indptr), shape=shape)
