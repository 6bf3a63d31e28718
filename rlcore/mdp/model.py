"""TabularMDP: the chapter's (S, A, T, R, gamma) as validated, read-only arrays.

Shapes: S = number of states, A = number of actions. ``transitions[s, a, s']`` is
T(s, a, s'); ``rewards[s, a]`` is R(s, a), the expected immediate reward. Large MDPs keep T
as one scipy.sparse matrix per action. Internally T is also viewed as one matrix of shape
(S * A, S) whose row ``s * A + a`` is T(s, a, .), so that a Bellman backup is one
matrix-vector product (:attr:`TabularMDP.transition_matrix`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

__all__ = ["ROW_SUM_TOLERANCE", "TabularMDP"]

#: How far a row of T may sum from 1.
ROW_SUM_TOLERANCE = 1e-8

#: Largest S * A * S that :attr:`TabularMDP.transitions` densifies for a sparse MDP.
_MAX_DENSE_ENTRIES = 50_000_000


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _first_index(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(mask)), mask.shape))


def _dense_transitions(transitions: Any) -> np.ndarray:
    array = np.asarray(transitions)
    if (
        array.dtype == object
        or not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer))
        or array.dtype == np.bool_
    ):
        raise ValueError(f"transitions must be a numeric array; got dtype {array.dtype}")
    if array.ndim != 3 or array.shape[0] != array.shape[2] or 0 in array.shape:
        raise ValueError(
            f"transitions must have shape (S, A, S) with S, A >= 1; got shape {array.shape}"
        )
    if array.dtype == np.float64 and array.flags.c_contiguous:
        return array.view()  # a read-only view below; the caller's array stays writeable
    return np.ascontiguousarray(array, dtype=np.float64)


def _validate_dense(
    transitions: np.ndarray, num_actions: int, rows: np.ndarray | None = None
) -> None:
    """Validate T as rows (n, S): all of it (row s * A + a), or a block of its rows ``rows``."""
    smallest = transitions.min(initial=0.0)  # NaN propagates: one pass for NaN and negatives
    if not smallest >= 0:
        row, s_next = _first_index(~(transitions >= 0))
        s, a = divmod(int(row if rows is None else rows[row]), num_actions)
        raise ValueError(
            f"transitions[{s}, {a}, {s_next}] = {transitions[row, s_next]} is not a "
            "probability (negative or NaN)"
        )
    _validate_row_sums(transitions.sum(axis=1), num_actions, rows)


def _validate_row_sums(
    row_sums: np.ndarray, num_actions: int, rows: np.ndarray | None = None
) -> None:
    """Check that each row of T (or of its rows ``rows``, for a block of them) sums to 1."""
    bad = ~(np.abs(row_sums - 1.0) <= ROW_SUM_TOLERANCE)
    if bad.any():
        row = int(np.argmax(bad))
        s, a = divmod(int(row if rows is None else rows[row]), num_actions)
        raise ValueError(
            f"transitions[{s}, {a}, :] sums to {float(row_sums[row])!r}; each row T(s, a, .) "
            f"must sum to 1 (within {ROW_SUM_TOLERANCE:g})"
        )


def _stack_actions(transitions: Sequence[Any]) -> sp.csr_matrix:
    """Stack one (S, S) sparse matrix per action into CSR rows ordered s * A + a."""
    num_actions = len(transitions)
    blocks: list[sp.csr_matrix] = []
    for action, block in enumerate(transitions):
        if not sp.issparse(block):
            raise ValueError(
                f"transitions[{action}] must be a scipy.sparse matrix; got {type(block).__name__}"
            )
        if block.shape[0] != block.shape[1] or (blocks and block.shape != blocks[0].shape):
            raise ValueError(
                f"transitions[{action}] has shape {block.shape}; every action's matrix must be "
                "square (S, S) with the same S"
            )
        blocks.append(sp.csr_matrix(block, dtype=np.float64))
    num_states = blocks[0].shape[0]
    order = (np.arange(num_states)[:, None] + num_states * np.arange(num_actions)).ravel()
    return sp.csr_matrix(sp.vstack(blocks, format="csr")[order])


def _sparse_matrix(
    matrix: sp.csr_matrix, num_actions: int, rows: np.ndarray | None = None
) -> sp.csr_matrix:
    """Validate a CSR T (S * A, S), row s * A + a, or T's rows ``rows``; return it canonical."""
    matrix.sum_duplicates()
    matrix.sort_indices()
    bad = ~(matrix.data >= 0) | ~np.isfinite(matrix.data)
    if bad.any():
        entry = int(np.argmax(bad))
        row = int(np.searchsorted(matrix.indptr, entry, side="right") - 1)
        s, a = divmod(int(row if rows is None else rows[row]), num_actions)
        raise ValueError(
            f"transitions[{s}, {a}, {int(matrix.indices[entry])}] = {matrix.data[entry]} is not "
            "a probability (negative or not finite)"
        )
    _validate_row_sums(np.asarray(matrix.sum(axis=1)).ravel(), num_actions, rows)
    return matrix


def _replace_csr_rows(
    matrix: sp.csr_matrix, rows: np.ndarray, block: sp.csr_matrix
) -> sp.csr_matrix:
    """``matrix`` with its rows ``rows`` (increasing) replaced by those of the canonical ``block``.

    Written in place when every row keeps its number of nonzeros; otherwise the nonzeros are
    copied once into new arrays. Either way rows stay in order and columns sorted.
    """
    indptr, starts = matrix.indptr, block.indptr
    old_lengths, new_lengths = indptr[rows + 1] - indptr[rows], np.diff(starts)
    if np.array_equal(old_lengths, new_lengths):
        entries = np.repeat(indptr[rows] - starts[:-1], new_lengths) + np.arange(block.nnz)
        matrix.data[entries], matrix.indices[entries] = block.data, block.indices
        return matrix
    # The old nonzeros kept lie between the rows replaced, cuts[2i]:cuts[2i + 1].
    cuts = [0, *np.column_stack([indptr[rows], indptr[rows + 1]]).ravel().tolist(), matrix.nnz]
    new = starts.tolist()

    def spliced(old: np.ndarray, added: np.ndarray) -> np.ndarray:
        pieces = [old[: cuts[1]]]
        for i in range(rows.size):
            pieces += [added[new[i] : new[i + 1]], old[cuts[2 * i + 2] : cuts[2 * i + 3]]]
        return np.concatenate(pieces)

    gained = np.concatenate([[0], np.cumsum(new_lengths - old_lengths)])  # after each row
    index_type = np.int64 if matrix.nnz + gained[-1] > np.iinfo(np.int32).max else indptr.dtype
    segments = np.diff([0, *(rows + 1).tolist(), indptr.size])
    new_indptr = indptr.astype(index_type) + np.repeat(gained.astype(index_type), segments)
    indices = spliced(matrix.indices, block.indices).astype(index_type, copy=False)
    replaced = sp.csr_matrix(
        (spliced(matrix.data, block.data), indices, new_indptr), shape=matrix.shape, copy=False
    )
    replaced.has_sorted_indices = True
    return replaced


def _check_rows(pairs: Any, num_rows: int) -> np.ndarray:
    """The rows s * A + a given to :meth:`TabularMDP.update_rows`, checked increasing."""
    array = np.asarray(pairs)
    integers = array.ndim == 1 and (array.dtype.kind in "iu" or array.size == 0)
    rows = array.astype(np.int64) if integers else np.array([-1])
    if rows.size and (rows[0] < 0 or rows[-1] >= num_rows or np.any(np.diff(rows) <= 0)):
        raise ValueError(
            f"pairs must be increasing rows s * A + a in 0..{num_rows - 1}; got {pairs!r}"
        )
    return rows


def _sparse_from_argument(transitions: Any, rewards: Any) -> tuple[sp.csr_matrix, int, int]:
    if sp.issparse(transitions):
        num_states = transitions.shape[1]
        reward_shape = np.shape(rewards)
        if len(reward_shape) != 2 or transitions.shape != (
            num_states * reward_shape[1],
            num_states,
        ):
            raise ValueError(
                f"a single sparse transitions matrix must have shape (S * A, S) with rows "
                f"s * A + a, A taken from rewards (S, A); got {transitions.shape} and rewards "
                f"{reward_shape}"
            )
        num_actions = reward_shape[1]
        matrix = sp.csr_matrix(transitions, dtype=np.float64, copy=True)
    else:
        if len(transitions) == 0:
            raise ValueError("transitions must hold one matrix per action; got an empty sequence")
        matrix = _stack_actions(transitions)
        num_states, num_actions = matrix.shape[1], len(transitions)
    return _sparse_matrix(matrix, num_actions), num_states, num_actions


class TabularMDP:
    """A finite MDP: transitions T(s, a, s'), rewards R(s, a), discount gamma.

    Args:
        transitions: T of shape (S, A, S), each row T[s, a, :] summing to 1; or, for large
            MDPs, a sequence of A scipy.sparse matrices of shape (S, S) (row s of matrix a
            is T(s, a, .)), the layout pymdptoolbox uses, or one scipy.sparse matrix of
            shape (S * A, S) whose row s * A + a is T(s, a, .).
        rewards: R(s, a) of shape (S, A); or R(s, a, s') of shape (S, A, S) (dense
            transitions only), which is reduced to R(s, a) = sum_s' T(s, a, s') R(s, a, s')
            and kept as :attr:`transition_rewards` so that a simulator can pay it.
        gamma: discount in [0, 1]. gamma = 1 is accepted; infinite-horizon solvers refuse it
            unless every policy reaches a terminal state.
        terminal: bool mask (S,); entering a terminal state ends the episode, and its value
            is 0. Default: no terminal states.
        initial: start distribution (S,), or one start state. Default: state 0.
        state_names, action_names: optional labels (S,) and (A,).

    Invalid input raises ValueError naming the offending index and value. A float64
    C-contiguous ``transitions`` array is not copied (the MDP keeps a read-only view of
    it), so that large MDPs cost no extra memory: do not modify it afterwards.

    >>> mdp = TabularMDP([[[0.5, 0.5]], [[0.0, 1.0]]], [[1.0], [0.0]], gamma=0.9)
    >>> mdp.num_states, mdp.num_actions
    (2, 1)
    >>> TabularMDP([[[0.5, 0.4]], [[0.0, 1.0]]], [[1.0], [0.0]], gamma=0.9)
    Traceback (most recent call last):
    ...
    ValueError: transitions[0, 0, :] sums to 0.9; each row T(s, a, .) must sum to 1 (within 1e-08)

    """

    def __init__(
        self,
        transitions: Any,
        rewards: Any,
        gamma: float,
        *,
        terminal: Any = None,
        initial: Any = None,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
    ) -> None:
        if sp.issparse(transitions) or (
            isinstance(transitions, (list, tuple)) and transitions and sp.issparse(transitions[0])
        ):
            matrix, num_states, num_actions = _sparse_from_argument(transitions, rewards)
            self._dense: np.ndarray | None = None
            self._matrix: np.ndarray | sp.csr_matrix = matrix
        else:
            dense = _dense_transitions(transitions)
            _validate_dense(dense.reshape(-1, dense.shape[2]), dense.shape[1])
            num_states, num_actions = dense.shape[0], dense.shape[1]
            self._dense = _frozen(dense)
            self._matrix = _frozen(dense.reshape(num_states * num_actions, num_states))
        self._num_states, self._num_actions = num_states, num_actions
        self._owns_arrays = False  # may update_rows write T and R? (not the caller's, a clone's)
        self._rewards, self._transition_rewards = self._check_rewards(rewards)
        self._gamma = self._check_gamma(gamma)
        self._terminal = _frozen(self._check_terminal(terminal))
        self._initial = _frozen(self._check_initial(initial))
        self._state_names = self._check_names(state_names, num_states, "state_names")
        self._action_names = self._check_names(action_names, num_actions, "action_names")

    # -- validation -------------------------------------------------------------------
    def _check_rewards(self, rewards: Any) -> tuple[np.ndarray, np.ndarray | None]:
        array = np.asarray(rewards)
        if (
            array.dtype == object
            or array.dtype == np.bool_
            or not np.issubdtype(array.dtype, np.number)
        ):
            raise ValueError(f"rewards must be a numeric array; got dtype {array.dtype}")
        array = np.array(array, dtype=np.float64)
        shape_sa = (self._num_states, self._num_actions)
        if array.shape not in (shape_sa, (*shape_sa, self._num_states)):
            raise ValueError(
                f"rewards has shape {array.shape}; expected {shape_sa} or "
                f"{(*shape_sa, self._num_states)} to match transitions"
            )
        if not np.all(np.isfinite(array)):
            index = _first_index(~np.isfinite(array))
            raise ValueError(
                f"rewards[{', '.join(map(str, index))}] = {array[index]} is not finite"
            )
        if array.ndim == 2:
            return _frozen(array), None
        if self._dense is None:
            raise ValueError("rewards of shape (S, A, S) need dense transitions; give R(s, a)")
        expected = np.einsum("ijk,ijk->ij", self._dense, array)
        return _frozen(expected), _frozen(array)

    @staticmethod
    def _check_gamma(gamma: Any) -> float:
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating, np.integer)):
            raise ValueError(f"gamma must be a number in [0, 1]; got {gamma!r}")
        if not 0.0 <= float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in [0, 1]; got {gamma!r}")
        return float(gamma)

    def _check_terminal(self, terminal: Any) -> np.ndarray:
        if terminal is None:
            return np.zeros(self._num_states, dtype=bool)
        mask = np.asarray(terminal)
        if mask.dtype != np.bool_:
            raise ValueError(f"terminal must be a bool mask of shape (S,); got dtype {mask.dtype}")
        if mask.shape != (self._num_states,):
            raise ValueError(f"terminal has shape {mask.shape}; expected ({self._num_states},)")
        return mask.copy()

    def _check_initial(self, initial: Any) -> np.ndarray:
        num_states = self._num_states
        if initial is None:
            initial = 0
        if isinstance(initial, (int, np.integer)) and not isinstance(initial, bool):
            if not 0 <= int(initial) < num_states:
                raise ValueError(f"initial state {initial!r} is outside 0..{num_states - 1}")
            distribution = np.zeros(num_states)
            distribution[int(initial)] = 1.0
            return distribution
        distribution = np.array(initial, dtype=np.float64)
        if distribution.shape != (num_states,):
            raise ValueError(
                f"initial has shape {distribution.shape}; expected a state or shape ({num_states},)"
            )
        if not np.all(distribution >= 0) or not np.all(np.isfinite(distribution)):
            index = int(np.argmax(~(distribution >= 0) | ~np.isfinite(distribution)))
            raise ValueError(f"initial[{index}] = {distribution[index]} is not a probability")
        if abs(distribution.sum() - 1.0) > ROW_SUM_TOLERANCE:
            raise ValueError(f"initial sums to {float(distribution.sum())!r}; it must sum to 1")
        return distribution

    @staticmethod
    def _check_names(names: Sequence[str] | None, size: int, what: str) -> tuple[str, ...] | None:
        if names is None:
            return None
        names = tuple(names)
        if len(names) != size or not all(isinstance(name, str) for name in names):
            raise ValueError(f"{what} must be {size} strings; got {names!r}")
        return names

    # -- the model ----------------------------------------------------------------------
    @property
    def num_states(self) -> int:
        """S, the number of states."""
        return self._num_states

    @property
    def num_actions(self) -> int:
        """A, the number of actions."""
        return self._num_actions

    @property
    def gamma(self) -> float:
        """The discount factor."""
        return self._gamma

    @property
    def is_sparse(self) -> bool:
        """Whether T is held as a scipy.sparse matrix."""
        return self._dense is None

    @property
    def transitions(self) -> np.ndarray:
        """T(s, a, s'), shape (S, A, S), read-only (densified on demand for sparse MDPs)."""
        if self._dense is not None:
            return self._dense
        entries = self._num_states**2 * self._num_actions
        if entries > _MAX_DENSE_ENTRIES:
            raise ValueError(
                f"this sparse MDP would need {entries} dense entries; use transition_matrix"
            )
        matrix = self._matrix.toarray()  # type: ignore[union-attr]
        return _frozen(matrix.reshape(self._num_states, self._num_actions, self._num_states))

    @property
    def transition_matrix(self) -> np.ndarray | sp.csr_matrix:
        """T as one (S * A, S) matrix, row s * A + a = T(s, a, .): ndarray or CSR."""
        return self._matrix

    @property
    def rewards(self) -> np.ndarray:
        """R(s, a), shape (S, A), read-only: the expected immediate reward."""
        return self._rewards

    @property
    def transition_rewards(self) -> np.ndarray | None:
        """R(s, a, s') of shape (S, A, S) when the MDP was given one, else None."""
        return self._transition_rewards

    @property
    def terminal(self) -> np.ndarray:
        """Bool mask (S,) of terminal states."""
        return self._terminal

    @property
    def initial(self) -> np.ndarray:
        """The start distribution, shape (S,)."""
        return self._initial

    @property
    def state_names(self) -> tuple[str, ...] | None:
        """Optional state labels."""
        return self._state_names

    @property
    def action_names(self) -> tuple[str, ...] | None:
        """Optional action labels."""
        return self._action_names

    def update_rows(
        self, pairs: Any, transitions: Any, rewards: Any, *, terminal: Any = None
    ) -> None:
        """Replace T(s, a, .) and R(s, a) of some pairs in place, validating those rows only.

        Only for the code that built this MDP and keeps it to itself, such as
        :class:`~rlcore.model_based.EstimatedMDP` (a learner's estimated model, a few rows
        of which change per step); never for an MDP you were given, such as ``env.mdp``:
        whatever holds it sees it change (arrays taken from it may or may not show it; a
        TabularEnv on it samples the old rows). Solutions computed before are unaffected.

        The rows are checked as the constructor checks T and R, and a refused update
        changes nothing; afterwards the MDP is what the constructor would build with these
        rows (validated, read-only, a sparse T canonical). A sparse T is written in place
        when each row keeps its number of nonzeros, else copied once; arrays the MDP does
        not own (the caller's, built on without a copy; those shared with :meth:`with_gamma`
        clones) are copied first. Refused for an MDP given R(s, a, s').

        Args:
            pairs: the rows s * A + a to replace, increasing, shape (k,).
            transitions: their new T(s, a, .), shape (k, S), an array or a scipy.sparse
                matrix (for a dense or a sparse MDP alike).
            rewards: their new R(s, a), shape (k,).
            terminal: a new terminal mask (S,); None keeps the current one.

        >>> mdp = TabularMDP([[[1.0, 0.0]], [[0.0, 1.0]]], [[0.0], [1.0]], gamma=0.9)
        >>> mdp.update_rows([0], [[0.5, 0.5]], [2.0])
        >>> mdp.transitions[0, 0].tolist(), mdp.rewards[:, 0].tolist()
        ([0.5, 0.5], [2.0, 1.0])

        """
        if self._transition_rewards is not None:
            raise ValueError("update_rows needs an MDP given R(s, a), not R(s, a, s')")
        num_states, num_actions = self._num_states, self._num_actions
        rows = _check_rows(pairs, num_states * num_actions)
        shape = transitions.shape if sp.issparse(transitions) else np.shape(transitions)
        if shape != (rows.size, num_states):
            raise ValueError(f"transitions has shape {shape}; expected ({rows.size}, {num_states})")
        values = np.array(rewards, dtype=np.float64)
        if values.shape != (rows.size,) or not np.all(np.isfinite(values)):
            raise ValueError(f"rewards must be finite, of shape ({rows.size},); got {rewards!r}")
        if self._dense is None:
            block: Any = sp.csr_matrix(transitions, dtype=np.float64, copy=True)
            block = _sparse_matrix(block, num_actions, rows)
        else:
            block = transitions.toarray() if sp.issparse(transitions) else transitions
            block = np.asarray(block, dtype=np.float64)
            _validate_dense(block, num_actions, rows)
        mask = None if terminal is None else _frozen(self._check_terminal(terminal))
        self._write_rows(rows, block, values)
        self._terminal = self._terminal if mask is None else mask

    def _write_rows(self, rows: np.ndarray, block: Any, rewards: np.ndarray) -> None:
        """Write checked rows into T and R (into copies first unless the MDP owns them)."""
        own = self._owns_arrays
        reward_table = self._rewards if own else self._rewards.copy()
        reward_table.flags.writeable = True
        reward_table.reshape(-1)[rows] = rewards
        self._rewards = _frozen(reward_table)
        if self._dense is not None:
            dense = self._dense if own else self._dense.copy()
            dense.flags.writeable = True
            dense.reshape(-1, self._num_states)[rows] = block
            self._dense = _frozen(dense)
            self._matrix = _frozen(dense.reshape(-1, self._num_states))
        else:
            matrix: Any = self._matrix if own else self._matrix.copy()
            self._matrix = _replace_csr_rows(matrix, rows, block)
        self._owns_arrays = True

    def with_gamma(self, gamma: float) -> TabularMDP:
        """Return the same MDP with another discount (arrays shared, not copied)."""
        clone = object.__new__(TabularMDP)
        clone.__dict__.update(self.__dict__)
        clone._gamma = self._check_gamma(gamma)
        clone._owns_arrays = self._owns_arrays = False  # shared now: update_rows copies first
        return clone

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (
            f"TabularMDP(num_states={self._num_states}, num_actions={self._num_actions}, "
            f"gamma={self._gamma}, {kind}, terminal={int(self._terminal.sum())})"
        )
