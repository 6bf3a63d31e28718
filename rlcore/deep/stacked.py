"""K copies of one MLP as stacked parameters, with a hand-written backward pass.

:class:`~rlcore.deep.batched.BatchedDQN` keeps the K Q-networks of its seeds here. A layer
is ``x @ W^T + b`` of every seed at once (``torch.bmm`` over (K, rows, in) inputs); its
backward pass is written out with the calls autograd makes for it (``bmm`` for the two
products, a sum over the rows for the bias, ``threshold_backward`` for ReLU), so the
gradients are autograd's float for float, and so the single network's
(tests/deep/test_batched_dqn.py compares every seed with the seed run alone).

Why not autograd: on a CPU a batched step of 16 small networks is a few milliseconds, and
autograd's graph, its fresh (K, rows, width) tensors (a megabyte each, which glibc maps and
faults in afresh at every allocation) and its out-of-place ReLU cost about as much as the
products. Here every intermediate lives in a buffer kept from step to step, the ReLUs run in
place, and the gradients are written straight into the parameters' ``grad``.

Shapes: K seeds, rows (a batch, or a chunk of targets), weights (K, out, in) (each seed's
``nn.Linear`` layout), biases (K, 1, out).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import torch

from rlcore.deep.adam import MOMENTS

__all__ = ["BLOCK", "NAIVE_BMM_BELOW", "Slot", "StackedMLP", "linear", "matmul"]


#: A seed's share of a stacked parameter must be a whole number of these floats (a cache
#: line, torch's vector width at most) for torch's vectorized CPU kernels (fused Adam, lerp)
#: to treat each seed's numbers as they treat one network's; other parameters are kept as K
#: separate tensors.
BLOCK = 16
#: torch's bmm multiplies matrices of fewer multiply-adds than this with its own loop, not
#: with the BLAS that ``mm`` (and so one network) uses (aten's LinearAlgebra.cpp).
NAIVE_BMM_BELOW = 400


def _seed_by_seed(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Whether ``bmm(a, b)``'s floats may differ from those of ``mm`` seed by seed.

    They may for products torch's bmm computes with its own loop, and for those with one
    row, one column or a contraction of one (which BLAS computes by other routines).
    """
    rows, inner, columns = a.shape[1], a.shape[2], b.shape[2]
    return rows * inner * columns < NAIVE_BMM_BELOW or 1 in (rows, inner, columns)


def matmul(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor) -> None:
    """``out[k] = a[k] @ b[k]`` for every seed k, each float as ``torch.mm(a[k], b[k])``."""
    if _seed_by_seed(a, b):
        for k in range(out.shape[0]):
            torch.mm(a[k], b[k], out=out[k])
    else:
        torch.bmm(a, b, out=out)


def linear(
    x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, out: torch.Tensor, relu: bool
) -> None:
    """``out[k] = x[k] @ weight[k]^T + bias[k]`` (then ReLU), each float as ``nn.Linear``.

    Where bmm's product is mm's (tests/deep/test_stacked.py), addmm's floats are that
    product with the bias then added, here in one compiled pass with the ReLU; elsewhere
    each seed runs addmm itself.
    """
    operand = weight.transpose(1, 2)
    if _seed_by_seed(x, operand):
        for k in range(out.shape[0]):
            torch.addmm(bias[k], x[k], operand[k], out=out[k])
        if relu:
            out.clamp_min_(0.0)  # torch.relu is clamp_min(x, 0)
    else:
        torch.bmm(x, operand, out=out)
        _add_bias(out.numpy(), bias.detach().numpy(), relu)


@numba.njit(cache=True, nogil=True)
def _add_bias(out: np.ndarray, bias: np.ndarray, relu: bool) -> None:  # pragma: no cover
    """Add the bias (K, 1, C) to every row of ``out``, then clamp_min(out, 0) if ``relu``.

    The floats are torch's: a float32 sum; clamp_min keeps -0.0 and NaN, and sends negative
    numbers to +0.0.
    """
    zero = np.float32(0.0)
    for k in range(out.shape[0]):
        for r in range(out.shape[1]):
            for c in range(out.shape[2]):
                value = out[k, r, c] + bias[k, 0, c]
                if relu and value < zero:
                    value = zero
                out[k, r, c] = value


@numba.njit(cache=True, nogil=True)
def _threshold_backward(grad: np.ndarray, output: np.ndarray) -> None:  # pragma: no cover
    """Set ``grad`` to 0 where ``output <= 0``, in place: threshold_backward(grad, output, 0).

    That is +0.0 where the output is -0.0 or negative; NaN outputs keep their gradient.
    """
    flat_grad, flat_output = grad.reshape(-1), output.reshape(-1)
    zero = np.float32(0.0)
    for i in range(flat_grad.size):
        if flat_output[i] <= zero:
            flat_grad[i] = zero


class Slot:
    """One parameter of the K networks: one stacked (K, ...) tensor, or K tensors.

    Each seed's part keeps the learner's own layout (a weight (out, in), a bias (1, out)). A
    parameter whose per-seed size is a whole number of blocks is one stacked tensor;
    otherwise it is kept as K tensors, so that every element takes the path of torch's
    vectorized kernels that it takes in one network. ``leaves`` are what the optimizer steps.
    """

    def __init__(self, tensors: list[torch.Tensor], trained: bool) -> None:
        self.count = len(tensors)
        self.split = tensors[0].numel() % BLOCK != 0
        detached = [tensor.detach().clone().unsqueeze(0) for tensor in tensors]
        self.leaves = detached if self.split else [torch.cat(detached)]
        for leaf in self.leaves:
            leaf.requires_grad_(trained)
        self._grad: torch.Tensor | None = None
        self._joined: torch.Tensor | None = None  # the split leaves' values, until changed

    def value(self) -> torch.Tensor:
        """(K, *shape): the leaf itself where stacked, else a copy kept until :meth:`changed`."""
        if not self.split:
            return self.leaves[0]
        if self._joined is None:
            self._joined = torch.cat(self.leaves)
        return self._joined

    def changed(self) -> None:
        """Say that the leaves' values changed (an optimizer step, a copy into them)."""
        self._joined = None

    def seed(self, k: int) -> torch.Tensor:
        """Seed k's part."""
        return self.leaves[k][0] if self.split else self.leaves[0][k]

    def leaf_of(self, k: int) -> tuple[torch.Tensor, int | None]:
        """(the leaf holding seed k, its index in the leaf, None for the whole leaf)."""
        return (self.leaves[k], None) if self.split else (self.leaves[0], k)

    def gradient(self) -> torch.Tensor:
        """The leaves' gradient as one (K, *shape) buffer kept from step to step.

        Where the slot is split, seed k's leaf's ``grad`` is row k of it.
        """
        if self._grad is None:
            self._grad = torch.zeros_like(torch.cat([leaf.detach() for leaf in self.leaves]))
            if self.split:
                for k, leaf in enumerate(self.leaves):
                    leaf.grad = self._grad[k : k + 1]
            else:
                self.leaves[0].grad = self._grad
        return self._grad

    def grad_rows(self) -> torch.Tensor:
        """The gradient, one row per seed in the learner's element order: (K, numel)."""
        return self.gradient().reshape(self.count, -1)

    def scale_grad(self, coefficient: torch.Tensor) -> None:
        """Multiply seed k's gradient by ``coefficient[k]``."""
        grad = self.gradient()
        grad.mul_(coefficient.reshape(self.count, *([1] * (grad.dim() - 1))))


class StackedMLP:
    """The K networks ``Linear, ReLU, ..., Linear`` of one layout, stacked in :class:`Slot`s.

    ``slots`` alternate weight and bias, layer by layer. :meth:`forward` evaluates (K, rows,
    D) inputs without a graph; :meth:`train_forward` keeps the activations that
    :meth:`backward` then uses to write every slot's gradient.
    """

    def __init__(self, layers: list[list[torch.nn.Linear]], trained: bool) -> None:
        self.slots: list[Slot] = []
        for index in range(len(layers[0])):
            self.slots.append(Slot([net[index].weight for net in layers], trained))
            self.slots.append(Slot([net[index].bias.unsqueeze(0) for net in layers], trained))
        self._buffers: dict[int, list[torch.Tensor]] = {}
        self._inputs: list[torch.Tensor] = []

    @property
    def leaves(self) -> list[torch.Tensor]:
        """Every tensor the optimizer steps, slot by slot."""
        return [leaf for slot in self.slots for leaf in slot.leaves]

    def changed(self) -> None:
        """Say that the parameters changed: call after every step of them or copy into them."""
        for slot in self.slots:
            slot.changed()

    def write_seed(self, k: int, layers: list[torch.nn.Linear]) -> None:
        """Copy seed k's weights and biases into one network's ``layers``."""
        with torch.no_grad():
            for index, layer in enumerate(layers):
                layer.weight.copy_(self.slots[2 * index].seed(k))
                layer.bias.copy_(self.slots[2 * index + 1].seed(k)[0])

    def stack_adam_state(
        self, optimizer: torch.optim.Optimizer, states: list[list[dict[str, Any] | None]]
    ) -> None:
        """Give ``optimizer`` (over :attr:`leaves`) the K seeds' Adam states.

        ``states[k]`` is seed k's state per parameter, in slot order (all empty: nothing to
        stack, as for fresh learners).
        """
        if all(not state for seed in states for state in seed):
            return
        for index, slot in enumerate(self.slots):
            entries: list[Any] = [seed[index] for seed in states]
            if any(not entry for entry in entries):
                raise ValueError("some learners have optimizer state and others none")
            groups = [[entry] for entry in entries] if slot.split else [entries]
            for leaf, group in zip(slot.leaves, groups, strict=True):
                optimizer.state[leaf] = {
                    "step": group[0]["step"].clone(),
                    **{
                        name: torch.stack([e[name].reshape(leaf.shape[1:]) for e in group])
                        for name in MOMENTS
                    },
                }

    def seed_adam_state(
        self, optimizer: torch.optim.Optimizer, k: int, parameters: list[torch.Tensor]
    ) -> dict[torch.Tensor, dict[str, Any]]:
        """Seed k's Adam state (copies), keyed by its own ``parameters`` in slot order."""
        seed_state = {}
        for slot, own in zip(self.slots, parameters, strict=True):
            leaf, row = slot.leaf_of(k)
            state = optimizer.state.get(leaf)
            if state:
                seed_state[own] = {
                    "step": state["step"].clone(),
                    **{
                        name: state[name][0 if row is None else row].reshape(own.shape).clone()
                        for name in MOMENTS
                    },
                }
        return seed_state

    def clip_grad_norms(self, max_norm: float) -> None:
        """Each seed's gradient to L2 norm at most ``max_norm``, as clip_grad_norm_ does it.

        The per-seed norm reduces as clip_grad_norm_ reduces: each parameter's norm over its
        elements in their own order, then the norm of those norms.
        """
        norms = [torch.linalg.vector_norm(slot.grad_rows(), dim=1) for slot in self.slots]
        total = torch.linalg.vector_norm(torch.stack(norms, dim=1), dim=1)  # (K, L) -> (K,)
        coefficient = torch.clamp(max_norm / (total + 1e-6), max=1.0)
        if bool((coefficient == 1.0).all()):  # a product with 1.0 changes no float
            return
        for slot in self.slots:
            slot.scale_grad(coefficient)

    def _activations(self, rows: int) -> list[torch.Tensor]:
        """A (K, rows, out) buffer per layer, kept for the next call with as many rows."""
        if rows not in self._buffers:
            count = self.slots[0].count
            self._buffers[rows] = [
                torch.empty(count, rows, self.slots[index].leaves[0].shape[1])
                for index in range(0, len(self.slots), 2)
            ]
        return self._buffers[rows]

    def _run(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Every layer's output for the input (K, rows, D): ReLU applied in place but the last."""
        with torch.no_grad():
            outputs = self._activations(x.shape[1])
            last = len(outputs) - 1
            for layer, out in enumerate(outputs):
                weight, bias = self.slots[2 * layer], self.slots[2 * layer + 1]
                linear(x, weight.value(), bias.value(), out, relu=layer < last)
                x = out
            return outputs

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Q(s, .) of every seed's rows: (K, rows, D) -> (K, rows, A).

        The result is a buffer of this object, valid until the next call with as many rows.
        """
        return self._run(x)[-1]

    def train_forward(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`forward`, keeping what :meth:`backward` needs."""
        outputs = self._run(x)
        self._inputs = [x, *outputs[:-1]]
        return outputs[-1]

    def backward(self, grad_output: torch.Tensor) -> None:
        """Every slot's gradient from d loss / d output (K, rows, A), as autograd computes it.

        The calls are those of addmm's and relu's derivatives: d bias = the gradient summed
        over the rows; d W = g^T @ x; d x = g @ W, then threshold_backward on the layer's
        input (the previous ReLU's output).
        """
        with torch.no_grad():
            g = grad_output
            scratch = self._scratch(g.shape[1])
            for layer in range(len(self._inputs) - 1, -1, -1):
                weight, bias = self.slots[2 * layer], self.slots[2 * layer + 1]
                x = self._inputs[layer]
                torch.sum(g, dim=1, keepdim=True, out=bias.gradient())
                matmul(g.transpose(1, 2), x, weight.gradient())  # (K, out, in)
                if layer > 0:
                    into = scratch[layer - 1]
                    matmul(g, weight.value(), into)
                    _threshold_backward(into.numpy(), x.numpy())
                    g = into

    def _scratch(self, rows: int) -> list[torch.Tensor]:
        """Buffers for d loss / d (each hidden layer's output) of ``rows`` rows."""
        key = -rows  # beside the activations of as many rows
        if key not in self._buffers:
            self._buffers[key] = [torch.empty_like(out) for out in self._activations(rows)[:-1]]
        return self._buffers[key]
