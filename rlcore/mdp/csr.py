"""The sparse Bellman product's kernel: ``out += A x`` for a CSR matrix, compiled by Numba.

``A @ x`` would allocate the product and then need a second pass to add the rewards; this
kernel accumulates into ``out`` (which holds R) in one pass over the nonzeros, in the same
order as SciPy's own CSR product (row by row, each row's sum started from ``out[i]``), and
releases the GIL, so row blocks can run in threads. It is compiled on first use and cached
on disk, so ``import rlcore`` never imports Numba.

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

__all__ = ["csr_matvec_add"]

_KERNEL: list[Callable[..., None]] = []


def _compiled() -> Callable[..., None]:
    if not _KERNEL:
        import numba

        @numba.njit(cache=True, nogil=True)
        def kernel(
            indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, x: np.ndarray,
            out: np.ndarray,
        ) -> None:  # pragma: no cover - compiled
            for row in range(out.shape[0]):
                total = out[row]
                for position in range(indptr[row], indptr[row + 1]):
                    total += data[position] * x[indices[position]]
                out[row] = total

        _KERNEL.append(kernel)
    return _KERNEL[0]


def csr_matvec_add(matrix: Any, x: np.ndarray, out: np.ndarray) -> None:
    """``out += matrix @ x`` in place, for a scipy CSR ``matrix`` with ``out.shape[0]`` rows."""
    if matrix.shape[0] != out.shape[0] or matrix.shape[1] != x.shape[0]:
        raise ValueError(f"shapes {matrix.shape}, {x.shape} and {out.shape} do not fit")
    # CSR indices are never negative: seen unsigned (no copy), Numba skips the wraparound
    # test of signed indices, which otherwise makes the loop about 1.5 times slower.
    _compiled()(_unsigned(matrix.indptr), _unsigned(matrix.indices), matrix.data, x, out)


def _unsigned(indices: np.ndarray) -> np.ndarray:
    return indices.view(np.uint64 if indices.dtype.itemsize == 8 else np.uint32)
