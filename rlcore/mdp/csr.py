"""The sparse Bellman kernels over a CSR T of shape (S * A, S), compiled by Numba.

- :func:`csr_matvec_add`: ``out += A x`` (:func:`csr_rows_add`: a run of A's rows).
  ``A @ x`` would allocate the product and then need a second pass to add the rewards; this kernel
  accumulates into ``out`` (which holds R) in one pass over the nonzeros, in the same order
  as SciPy's own CSR product (row by row, each row's sum started from ``out[i]``). A
  synchronous sweep (:class:`rlcore.mdp.bellman.BellmanOperator`) is this product followed
  by NumPy's elementwise max over actions, difference and bounds (measured faster than the
  same fused into the loop over rows, whose reductions keep the compiler from vectorising:
  about 1.9x on a 10^4-state forest).
- :func:`gauss_seidel_sweep`: one Gauss-Seidel sweep, in increasing or decreasing state
  order, fused with the synchronous Bellman residual of the values it starts from.

Every kernel releases the GIL (row blocks can run in threads), sees CSR indices as
unsigned (no copy; Numba then skips the wraparound test of signed indices, which otherwise
makes the loop about 1.5 times slower), and is compiled on first use and cached on disk,
so ``import rlcore`` never imports Numba. T's nonzeros are given with gamma folded in.

>>> import numpy as np, scipy.sparse as sp
>>> matrix = sp.csr_matrix(np.array([[0.5, 0.5], [0.0, 1.0]]))
>>> out = np.array([1.0, 2.0])
>>> csr_matvec_add(matrix, np.array([10.0, 20.0]), out)
>>> out.tolist()
[16.0, 22.0]
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["csr_matvec_add", "csr_rows_add", "gauss_seidel_sweep"]

_KERNELS: dict[str, Callable[..., Any]] = {}


def _compiled(name: str) -> Callable[..., Any]:
    """The kernel ``name``, compiled (or loaded from Numba's disk cache) on first use."""
    if not _KERNELS:
        import numba

        jit = numba.njit(cache=True, nogil=True)
        _KERNELS.update(
            matvec_add=jit(_matvec_add),
            gauss_seidel=jit(_gauss_seidel_rows),
        )
    return _KERNELS[name]


def _matvec_add(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    x: np.ndarray,
    out: np.ndarray,
    first_row: int,
) -> None:  # pragma: no cover - compiled
    for index in range(out.shape[0]):
        row = first_row + index
        total = out[index]
        for position in range(indptr[row], indptr[row + 1]):
            total += data[position] * x[indices[position]]
        out[index] = total


def _gauss_seidel_rows(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    rewards: np.ndarray,
    terminal: np.ndarray,
    old: np.ndarray,
    new: np.ndarray,
    num_actions: int,
    reverse: bool,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """One Gauss-Seidel sweep from ``old`` into ``new``; bounds of (B old - old).

    A successor already updated in this sweep is read from ``new``, any other from ``old``;
    a row's self-transition is solved for (q = (R + gamma sum_(s' != s) T V) / (1 - gamma
    T(s, a, s))). The synchronous backup of ``old`` is summed beside it, in the order of
    :func:`csr_matvec_add` (from R, then the row's nonzeros in order), so its bounds equal
    those of a synchronous sweep bit for bit.
    """
    num_states = old.shape[0]
    low, high = np.inf, -np.inf
    for step in range(num_states):
        state = num_states - 1 - step if reverse else step
        if terminal[state]:
            new[state] = 0.0
            low, high = min(low, 0.0), max(high, 0.0)
            continue
        best, best_synchronous = -np.inf, -np.inf
        for row in range(state * num_actions, (state + 1) * num_actions):
            synchronous = fresh = rewards[row]
            self_weight = 0.0
            for position in range(indptr[row], indptr[row + 1]):
                successor, weight = indices[position], data[position]
                value = old[successor]
                synchronous += weight * value
                if successor == state:
                    self_weight += weight
                elif (successor > state) if reverse else (successor < state):
                    fresh += weight * new[successor]
                else:
                    fresh += weight * value
            best = max(best, fresh / (1.0 - self_weight))
            best_synchronous = max(best_synchronous, synchronous)
        new[state] = best
        change = best_synchronous - old[state]
        low, high = min(low, change), max(high, change)
    return low, high


def _unsigned(indices: np.ndarray) -> np.ndarray:
    return indices.view(np.uint64 if indices.dtype.itemsize == 8 else np.uint32)


def _csr(matrix: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return _unsigned(matrix.indptr), _unsigned(matrix.indices), matrix.data


def csr_matvec_add(matrix: Any, x: np.ndarray, out: np.ndarray) -> None:
    """``out += matrix @ x`` in place, for a scipy CSR ``matrix`` with ``out.shape[0]`` rows."""
    if matrix.shape[0] != out.shape[0] or matrix.shape[1] != x.shape[0]:
        raise ValueError(f"shapes {matrix.shape}, {x.shape} and {out.shape} do not fit")
    _compiled("matvec_add")(*_csr(matrix), x, out, 0)


def csr_rows_add(matrix: Any, x: np.ndarray, out: np.ndarray, first_row: int) -> None:
    """``out += matrix[first_row : first_row + len(out)] @ x`` in place (a block of rows)."""
    if first_row < 0 or first_row + out.shape[0] > matrix.shape[0] or (
        matrix.shape[1] != x.shape[0]
    ):
        raise ValueError(
            f"shapes {matrix.shape}, {x.shape} and {out.shape} from row {first_row} do not fit"
        )
    _compiled("matvec_add")(*_csr(matrix), x, out, first_row)


def _check_sweep(matrix: Any, rewards: np.ndarray, terminal: np.ndarray, *vectors: Any) -> int:
    """The number of actions A, after checking that T, R, terminal and V fit together."""
    num_states = terminal.shape[0]
    if (
        matrix.shape[1] != num_states
        or num_states == 0
        or matrix.shape[0] % num_states
        or rewards.shape != (matrix.shape[0],)
        or any(vector.shape != (num_states,) for vector in vectors)
    ):
        raise ValueError(
            f"T of shape {matrix.shape}, R of shape {rewards.shape} and vectors of shapes "
            f"{[terminal.shape, *(vector.shape for vector in vectors)]} do not fit"
        )
    return int(matrix.shape[0] // num_states)


def gauss_seidel_sweep(
    matrix: Any,
    rewards: np.ndarray,
    terminal: np.ndarray,
    old: np.ndarray,
    new: np.ndarray,
    *,
    reverse: bool = False,
) -> tuple[float, float]:
    """One Gauss-Seidel sweep from ``old`` into ``new``, fused with the residual of ``old``.

    States are updated in increasing order (decreasing with ``reverse``); each reads the
    values already updated in this sweep from ``new`` and the others from ``old``, and
    solves for its own self-transition. Returns the min and max of B(old) - old, the
    synchronous Bellman residual of ``old`` (0 on terminal states, which stay at 0), with
    B(old)(s) = max_a [R(s, a) + sum_s' matrix[s * A + a, s'] old(s')] summed as
    :func:`csr_matvec_add` sums it. ``matrix`` has gamma folded in (gamma < 1 wherever a
    state's own action can keep it in place with certainty).

    >>> import numpy as np, scipy.sparse as sp
    >>> # a chain 0 -> 1 -> 2 (terminal), reward 1 on each move, gamma 0.5
    >>> matrix = sp.csr_matrix(0.5 * np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0, 0, 1.0]]))
    >>> old, new = np.zeros(3), np.zeros(3)
    >>> gauss_seidel_sweep(matrix, np.array([1.0, 1.0, 0.0]), np.array([False, False, True]),
    ...                    old, new, reverse=True)
    (0.0, 1.0)
    >>> new.tolist()  # decreasing order: state 1 first, then state 0 reads its new value
    [1.5, 1.0, 0.0]
    """
    num_actions = _check_sweep(matrix, rewards, terminal, old, new)
    kernel = _compiled("gauss_seidel")
    return kernel(*_csr(matrix), rewards, terminal, old, new, num_actions, reverse)
