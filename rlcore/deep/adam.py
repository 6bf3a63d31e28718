"""The DQN learners' optimizer step, the floats of torch's own with less bookkeeping.

Adam (:class:`KeptAdam`), its moments kept out of the subnormal range
(:func:`flush_subnormal_moments`), and the gradient clipping (:func:`clip_grad_norm`).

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
from typing import Any, cast

import numba
import numba.typed
import numpy as np
import torch

__all__ = ["MOMENTS", "KeptAdam", "clip_grad_norm", "flush_subnormal_moments"]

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


class KeptAdam:
    """A fused CPU Adam stepped with its bookkeeping done once, then its moments flushed.

    ``torch.optim.Adam.step`` gathers at every step each parameter's gradient, moments and
    step count (``_init_group``), groups them by device, and adds 1 to each parameter's
    step-count tensor separately before its one kernel call; over the 20 to 70 stacked
    tensors of :class:`~rlcore.deep.BatchedDQN` that is a tenth of a millisecond or more a
    step. :meth:`step` takes the first step through ``optimizer.step()`` (which creates the
    state), then keeps the state's tensors, makes the step counts views of one tensor (one
    addition counts them all), and calls the kernel ``optimizer.step()`` calls
    (``torch._fused_adam_``) with its arguments: the same floats (tests/deep/test_adam.py;
    the batched tests compare every seed with ``DQN``, which steps through
    ``optimizer.step()``). One parameter group, no amsgrad, weight decay or maximize. A step
    where some parameter has no gradient, or after anything else replaced the state's
    tensors (``load_state_dict``; ``BatchedDQN.sync`` writing a seed's state into its
    learner), goes through ``optimizer.step()`` again, and the state is kept anew.
    """

    def __init__(self, optimizer: torch.optim.Adam) -> None:
        (group,) = optimizer.param_groups
        if not group["fused"] or group["amsgrad"] or group["weight_decay"] or group["maximize"]:
            raise ValueError("KeptAdam steps a fused Adam without amsgrad, decay or maximize")
        self.optimizer = optimizer
        self._params: list[torch.Tensor] = list(group["params"])
        self._moments: tuple[list[torch.Tensor], list[torch.Tensor]] | None = None
        self._counts = torch.zeros(0)  # every parameter's step count, one tensor
        self._steps: list[torch.Tensor] = []  # views of it, the state's "step"s
        self._arrays: Any = None

    def _keep(self) -> None:
        states = [self.optimizer.state[p] for p in self._params]
        self._moments = ([s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states])
        self._counts = torch.stack([state["step"] for state in states])
        self._steps = list(self._counts.unbind(0))
        for state, step in zip(states, self._steps, strict=True):
            state["step"] = step
        moments = [*self._moments[0], *self._moments[1]]
        self._arrays = numba.typed.List([m.detach().numpy().reshape(-1) for m in moments])

    def _kept(self) -> bool:
        """Whether the state still holds the kept tensors (nothing replaced them)."""
        if self._moments is None:
            return False
        states = self.optimizer.state
        for p, first, second, step in zip(self._params, *self._moments, self._steps,
                                          strict=True):  # fmt: skip
            state = states.get(p)
            if (state is None or state.get("exp_avg") is not first
                    or state.get("exp_avg_sq") is not second
                    or state.get("step") is not step):  # fmt: skip
                return False
        return True

    def step(self) -> None:
        """One Adam step of every parameter from its ``grad``, then the subnormal flush."""
        grads = [p.grad for p in self._params]
        if not self._kept() or any(grad is None for grad in grads):
            self.optimizer.step()
            flush_subnormal_moments(self.optimizer)
            if all(p in self.optimizer.state for p in self._params):
                self._keep()
            return
        assert self._moments is not None
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        with torch.no_grad():  # as optimizer.step() runs it
            self._counts.add_(1)
            torch._fused_adam_(
                self._params, cast(list[torch.Tensor], grads), *self._moments, [], self._steps,
                amsgrad=False,
                lr=group["lr"], beta1=beta1, beta2=beta2, weight_decay=0.0, eps=group["eps"],
                maximize=False, grad_scale=None, found_inf=None,
            )  # fmt: skip
        _flush(self._arrays)


def clip_grad_norm(parameters: list[torch.Tensor], max_norm: float) -> None:
    """Scale the gradients to global L2 norm at most ``max_norm``, as torch does it.

    ``torch.nn.utils.clip_grad_norm_(parameters, max_norm, foreach=True)`` for parameters of
    one device and dtype (DQN's: float32 on the CPU), without its grouping by device and
    dtype: the same kernels in the same order, hence the same floats
    (tests/deep/test_adam.py), for a tenth of its time. Parameters without a gradient are
    left out, as torch leaves them out.
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return
    norms = torch._foreach_norm(grads, 2.0)  # noqa: SLF001 - the kernel clip_grad_norm_ calls
    total = torch.linalg.vector_norm(torch.stack(norms), 2.0)
    torch._foreach_mul_(grads, torch.clamp(max_norm / (total + 1e-6), max=1.0))


@numba.njit(cache=True, nogil=True)
def _flush(arrays: Any) -> None:  # pragma: no cover - compiled
    tiny = np.float32(1.1754943508222875e-38)
    for values in arrays:
        for i in range(values.size):
            if abs(values[i]) < tiny:
                values[i] = 0.0
