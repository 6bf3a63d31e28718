"""The Bellman backup as one matrix-vector product, and policy-restricted matrices.

With T viewed as one (S * A, S) matrix (row s * A + a), the backup
Q(s, a) = R(s, a) + gamma sum_s' T(s, a, s') V(s') of equation 13.2 is one matrix-vector
product: one pass over T, through BLAS for dense MDPs and a CSR product for sparse ones.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import scipy.sparse as sp

from rlcore.mdp.csr import csr_rows_add, gauss_seidel_sweep
from rlcore.mdp.model import TabularMDP

#: Dense T with at most this many entries is copied with gamma folded in.
SMALL_DENSE_ENTRIES = 65_536

#: Sparse T with at least this many nonzeros is multiplied in parallel row blocks.
PARALLEL_NONZEROS = 1_000_000

__all__ = [
    "BellmanOperator",
    "check_policy",
    "max_over_actions",
    "policy_model",
    "reachable_forever",
    "trapped_states",
]


class BellmanOperator:
    """Q = R + gamma T V for one MDP, with storage reused across sweeps.

    Dense T is used as it is (no copy) through BLAS; sparse T as CSR, through the compiled
    product of :mod:`rlcore.mdp.csr` (one pass over the nonzeros, into the Q rows, then
    NumPy's max over actions, difference and bounds), and its Gauss-Seidel kernel. Terminal
    states are worth 0: :meth:`backup` writes 0 there, so they never feed a bootstrap.

    Args:
        mdp: the MDP.
        dtype: float64 (default) or float32 (a float32 copy of T: half the bytes per sweep).
        threads: for sparse T, the number of blocks of states swept in parallel threads
            (the kernels release the GIL; the result does not depend on the number).
            Default: the available cores, at most 4, when T has at least PARALLEL_NONZEROS
            nonzeros, else 1. Dense T uses BLAS's own threads (limit them with
            threadpoolctl). A Gauss-Seidel sweep is sequential: one thread.

    """

    def __init__(
        self, mdp: TabularMDP, dtype: Any = np.float64, threads: int | None = None
    ) -> None:
        dtype = np.dtype(dtype)
        if dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype must be float64 or float32; got {dtype}")
        self.num_states, self.num_actions, self.dtype = mdp.num_states, mdp.num_actions, dtype
        self._scale = dtype.type(mdp.gamma)  # what the product still has to multiply by
        matrix: Any = mdp.transition_matrix
        self.sparse = sp.issparse(matrix)
        self.rewards = mdp.rewards.reshape(-1).astype(dtype)
        self.terminal = np.flatnonzero(mdp.terminal)
        self._terminal_mask = np.array(mdp.terminal)
        self._q = np.empty(self.num_states * self.num_actions, dtype=dtype)
        self._blocks: list[tuple[int, int]] = []
        self._pool: ThreadPoolExecutor | None = None
        if not self.sparse:
            if matrix.size <= SMALL_DENSE_ENTRIES:  # cheap to copy: fold gamma in, save a pass
                self.matrix: Any = (matrix * mdp.gamma).astype(dtype)
                self._scale = dtype.type(1.0)
            else:  # no copy of a large T
                self.matrix = matrix.astype(dtype, copy=False)
            return
        # gamma is folded into a copy of the nonzeros (indices shared): Q = R + (gamma T) V.
        scaled = (matrix.data * mdp.gamma).astype(dtype)
        self.matrix = sp.csr_matrix((scaled, matrix.indices, matrix.indptr), shape=matrix.shape)
        threads = _default_threads(self.matrix.nnz) if threads is None else threads
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer; got {threads!r}")
        self._blocks = _state_blocks(self.matrix.indptr, threads, self.num_actions)
        self._difference = np.empty(self.num_states, dtype=dtype)
        self._block_terminal = [
            self.terminal[(self.terminal >= first) & (self.terminal < last)]
            for first, last in self._blocks
        ]
        if len(self._blocks) > 1:
            self._pool = ThreadPoolExecutor(len(self._blocks))

    def __del__(self) -> None:
        if getattr(self, "_pool", None) is not None:
            self._pool.shutdown(wait=False)  # type: ignore[union-attr]

    def _sparse_sweep(
        self, values: np.ndarray, out: np.ndarray | None, bounds: bool = True
    ) -> tuple[float, float]:
        """Q rows into the Q storage, max_a Q into ``out``; bounds of ``out - values``.

        ``out`` None: the Q rows only; ``bounds`` False: no bounds ((nan, nan) returned).

        Per block of states: R + (gamma T) V by the compiled product, then NumPy's
        elementwise max over actions, terminal states set to 0, the difference and its
        bounds (csr.py says why not fused).
        """
        vector = values.astype(self.dtype, copy=False)
        num_actions = self.num_actions

        def work(index: int) -> tuple[float, float]:
            first, last = self._blocks[index]
            rows = self._q[first * num_actions : last * num_actions]
            np.copyto(rows, self.rewards[first * num_actions : last * num_actions])
            csr_rows_add(self.matrix, vector, rows, first * num_actions)
            if out is None:
                return math.nan, math.nan
            block_out = out[first:last]
            max_over_actions(rows.reshape(-1, num_actions), block_out)
            terminal = self._block_terminal[index]
            if terminal.size:
                out[terminal] = 0.0
            if not bounds:
                return math.nan, math.nan
            change = self._difference[first:last]
            np.subtract(block_out, vector[first:last], out=change)
            return float(change.min()), float(change.max())

        indices = range(len(self._blocks))
        found = [work(i) for i in indices] if self._pool is None else list(
            self._pool.map(work, indices)
        )
        return min(low for low, _ in found), max(high for _, high in found)

    @property
    def nbytes(self) -> int:
        """Bytes one backup reads from T."""
        if self.sparse:
            matrix = self.matrix
            return int(matrix.data.nbytes + matrix.indices.nbytes + matrix.indptr.nbytes)
        return int(self.matrix.nbytes)

    def q_values(self, values: np.ndarray) -> np.ndarray:
        """Q of shape (S, A) for V, which must be 0 on terminal states (reused storage)."""
        if self.sparse:
            self._sparse_sweep(values, None)
        else:
            np.dot(self.matrix, values, out=self._q)
            if self._scale != 1.0:
                self._q *= self._scale
            self._q += self.rewards
        return self._q.reshape(self.num_states, self.num_actions)

    def backup(self, values: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write max_a Q(s, a) into ``out`` (0 on terminal states) and return Q (S, A)."""
        if self.sparse:
            self._sparse_sweep(values, out, bounds=False)
            return self._q.reshape(self.num_states, self.num_actions)
        q_values = self.q_values(values)
        max_over_actions(q_values, out)
        if self.terminal.size:
            out[self.terminal] = 0.0
        return q_values

    def sweep(
        self, values: np.ndarray, out: np.ndarray, difference: np.ndarray | None = None
    ) -> tuple[np.ndarray, float, float]:
        """One sweep of value iteration with its stopping statistics.

        Writes max_a Q(s, a) into ``out`` (0 on terminal states) and, for dense T,
        ``out - values`` into ``difference``; returns (Q (S, A), min difference, max
        difference). For sparse T each thread does all of this for its own block of
        states (``difference`` is not written).
        """
        if self.sparse:
            low, high = self._sparse_sweep(values, out)
            return self._q.reshape(self.num_states, self.num_actions), low, high
        q_values = self.backup(values, out)
        if difference is None:
            difference = np.empty_like(out)
        np.subtract(out, values, out=difference)
        return q_values, float(difference.min()), float(difference.max())

    def gauss_seidel(self, old: np.ndarray, new: np.ndarray, reverse: bool) -> tuple[float, float]:
        """One Gauss-Seidel sweep from ``old`` into ``new`` (sparse T only, one thread).

        States in increasing order (decreasing with ``reverse``), each reading the values
        already updated from ``new``; returns the bounds of B(old) - old, the synchronous
        residual of ``old``, equal bit for bit to those of :meth:`sweep` from ``old``.
        """
        if not self.sparse:
            raise ValueError("Gauss-Seidel sweeps need a sparse MDP")
        return gauss_seidel_sweep(
            self.matrix, self.rewards, self._terminal_mask, old, new, reverse=reverse
        )


def _default_threads(nonzeros: int) -> int:
    """Threads for a sparse product: the available cores (at most 4) for large T, else 1."""
    if nonzeros < PARALLEL_NONZEROS:
        return 1
    available = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(4, available or 1))


def _state_blocks(indptr: np.ndarray, count: int, num_actions: int) -> list[tuple[int, int]]:
    """Split the states into ``count`` runs (first, last) of about equal nonzeros."""
    num_states = (indptr.shape[0] - 1) // num_actions
    targets = np.linspace(0, indptr[-1], count + 1)
    cuts = np.unique(np.searchsorted(indptr[::num_actions], targets).clip(0, num_states))
    cuts[0], cuts[-1] = 0, num_states
    return [(int(first), int(last)) for first, last in itertools.pairwise(cuts) if last > first]


def max_over_actions(q_values: np.ndarray, out: np.ndarray) -> np.ndarray:
    """max_a Q(s, a) into ``out``.

    For a few actions (A <= 16) a chain of elementwise maxima over the A columns, which is
    much faster than NumPy's reduction along a short last axis (docs/mdp.md gives figures).
    """
    num_actions = q_values.shape[1]
    if num_actions == 1:
        out[:] = q_values[:, 0]
    elif num_actions <= 16:
        np.maximum(q_values[:, 0], q_values[:, 1], out=out)
        for action in range(2, num_actions):
            np.maximum(out, q_values[:, action], out=out)
    else:
        np.max(q_values, axis=1, out=out)
    return out


def check_policy(mdp: TabularMDP, policy: Any) -> np.ndarray:
    """Validate a deterministic (S,) or stochastic (S, A) policy; return it as an array."""
    array = np.asarray(policy)
    num_states, num_actions = mdp.num_states, mdp.num_actions
    if array.shape == (num_states,) and np.issubdtype(array.dtype, np.integer):
        bad = (array < 0) | (array >= num_actions)
        if bad.any():
            state = int(np.argmax(bad))
            raise ValueError(
                f"policy[{state}] = {int(array[state])} is not an action in 0..{num_actions - 1}"
            )
        return array.astype(np.intp)
    if array.shape == (num_states, num_actions) and np.issubdtype(array.dtype, np.floating):
        bad_entry = ~(array >= 0) | ~np.isfinite(array)
        if bad_entry.any():
            s, a = np.unravel_index(int(np.argmax(bad_entry)), array.shape)
            raise ValueError(f"policy[{s}, {a}] = {array[s, a]} is not a probability")
        sums = array.sum(axis=1)
        bad = np.abs(sums - 1.0) > 1e-8
        if bad.any():
            state = int(np.argmax(bad))
            raise ValueError(f"policy[{state}, :] sums to {float(sums[state])!r}; it must sum to 1")
        return array.astype(np.float64)
    raise ValueError(
        f"policy must be an int array of shape ({num_states},) or a float array of shape "
        f"({num_states}, {num_actions}); got dtype {array.dtype} and shape {array.shape}"
    )


def policy_model(mdp: TabularMDP, policy: np.ndarray) -> tuple[Any, np.ndarray]:
    """Return (P_pi, R_pi) for a checked policy, terminal rows and columns zeroed.

    P_pi has shape (S, S) (ndarray or CSR); R_pi has shape (S,).
    """
    num_states, num_actions = mdp.num_states, mdp.num_actions
    keep = (~mdp.terminal).astype(np.float64)
    matrix = mdp.transition_matrix
    if policy.ndim == 1:
        rows = np.arange(num_states) * num_actions + policy
        transitions = matrix[rows]
        rewards = mdp.rewards[np.arange(num_states), policy]
    else:
        weights = sp.csr_matrix(
            (
                policy.ravel(),
                np.arange(num_states * num_actions),
                np.arange(num_states + 1) * num_actions,
            ),
            shape=(num_states, num_states * num_actions),
        )
        transitions = weights @ matrix
        rewards = (policy * mdp.rewards).sum(axis=1)
    if sp.issparse(transitions):
        transitions = sp.csr_matrix(sp.diags(keep) @ transitions @ sp.diags(keep))
    else:
        transitions = np.asarray(transitions) * keep[:, None] * keep[None, :]
    return transitions, rewards * keep


def reachable_forever(mdp: TabularMDP) -> np.ndarray:
    """Bool mask of states from which some policy can avoid every terminal state forever.

    The greatest set X of non-terminal states such that every s in X has an action whose
    successors all lie in X. With gamma = 1, values are finite for every policy only when
    X is empty.
    """
    return trapped_states(mdp.transition_matrix, ~mdp.terminal, mdp.num_actions)


def trapped_states(matrix: Any, candidates: np.ndarray, num_actions: int) -> np.ndarray:
    """The greatest subset X of ``candidates`` closed under some action in each state.

    ``matrix`` has shape (S * A, S) and may be substochastic: a row's missing mass counts as
    leaving X. Computed in waves backwards from the states outside X: O(nonzeros).
    """
    num_states = candidates.shape[0]
    by_column = sp.csc_matrix(matrix)
    by_column.eliminate_zeros()
    row_sums = np.asarray(by_column.sum(axis=1)).ravel()
    pair_leaves = row_sums < 1.0 - 1e-9
    inside = candidates.copy()
    removed = np.flatnonzero(~inside)
    while True:
        pair_leaves[by_column[:, removed].tocoo().row] = True
        now_out = inside & pair_leaves.reshape(num_states, num_actions).all(axis=1)
        if not now_out.any():
            return inside
        inside &= ~now_out
        removed = np.flatnonzero(now_out)
