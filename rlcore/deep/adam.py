"""Adam's moments kept out of the subnormal range (:func:`flush_subnormal_moments`).

A weight whose gradient stays zero (a dead ReLU unit's) has its first moment multiplied by
beta1 = 0.9 at every step, so it sinks below float32's smallest normal number (1.18e-38)
within a few hundred steps: after 2,500 gradient steps of rlcore's CartPole defaults, 31% of
the hidden layer's first moments were subnormal. Arithmetic on subnormal floats is an order
of magnitude slower on x86 CPUs (a microcode assist per operation): Adam's step took up to
4x longer. Both DQN learners therefore set moments below the smallest normal float to zero
after each Adam step.

This changes no parameter: a moment m < 1.18e-38 moves a weight by at most
lr * m / eps < 1.2e-33 (lr 1e-3, eps 1e-8), below half an ulp of any weight above 1e-26,
and a second moment v < 1.18e-38 adds sqrt(v) < 1.1e-19 to a denominator of at least eps
(tests/deep/test_adam.py trains with and without it: the same weights). Unlike the CPU's
flush-to-zero mode (``torch.set_flush_denormal``), it is the same on every thread count and
touches nothing else in the process.

>>> import torch
>>> p = torch.nn.Parameter(torch.ones(3))
>>> optimizer = torch.optim.Adam([p])
>>> p.grad = torch.ones(3)
>>> optimizer.step()
>>> optimizer.state[p]["exp_avg"][0] = 1e-40  # subnormal
>>> flush_subnormal_moments(optimizer)
>>> optimizer.state[p]["exp_avg"].tolist()
[0.0, 0.10000000149011612, 0.10000000149011612]
"""

from __future__ import annotations

import weakref
from typing import Any

import numba
import numba.typed
import numpy as np
import torch

__all__ = ["MOMENTS", "flush_subnormal_moments"]

#: The moment buffers of torch's Adam, per parameter.
MOMENTS = ("exp_avg", "exp_avg_sq")

#: optimizer -> (its moments' addresses, NumPy views of them): built once per set of moments
#: (a view holds its tensor, so a new moment has a new address).
_ARRAYS: weakref.WeakKeyDictionary[torch.optim.Optimizer, tuple[tuple[int, ...], Any]] = (
    weakref.WeakKeyDictionary()
)


def flush_subnormal_moments(optimizer: torch.optim.Optimizer) -> None:
    """Set every float32 moment of ``optimizer`` below the smallest normal float to 0."""
    moments = [
        moment
        for state in optimizer.state.values()
        for name in MOMENTS
        if (moment := state.get(name)) is not None and moment.dtype == torch.float32
    ]
    if not moments:
        return
    key = tuple(moment.data_ptr() for moment in moments)
    cached = _ARRAYS.get(optimizer)
    if cached is None or cached[0] != key:
        if not all(moment.is_contiguous() for moment in moments):  # pragma: no cover
            raise ValueError("Adam's moments are not contiguous")  # torch allocates them so
        arrays = numba.typed.List([moment.detach().numpy().reshape(-1) for moment in moments])
        cached = _ARRAYS[optimizer] = (key, arrays)
    _flush(cached[1])


@numba.njit(cache=True, nogil=True)
def _flush(arrays: Any) -> None:  # pragma: no cover - compiled
    tiny = np.float32(1.1754943508222875e-38)
    for values in arrays:
        for i in range(values.size):
            if abs(values[i]) < tiny:
                values[i] = 0.0
