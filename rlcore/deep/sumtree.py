"""Sum-tree and min-tree over a fixed number of leaves: prioritized replay's index (NumPy).

A complete binary tree stored as one array ``nodes`` of 2L entries, L the least power of two
>= ``capacity``: node 1 is the root, node i has children 2i and 2i + 1, and the leaves are
nodes L .. L + capacity - 1 (the L - capacity padding leaves hold the empty value: 0 for a
sum, +inf for a min). Every internal node is recomputed from its two children, never
adjusted by a difference, so the tree is a function of its leaves alone (no drift, and
rebuilding from saved leaves gives the same tree bit for bit).

Everything is vectorized over a batch: :meth:`SumTree.find` descends the tree level by
level for n prefix sums at once (``log2 L`` NumPy steps, whatever n), and :meth:`update`
recomputes the parents of many changed leaves level by level. :meth:`write` sets one leaf
and leaves its ancestors for the next read (at most :data:`PENDING_LIMIT` writes wait), so
that storing an experience costs O(1).

Reference: Schaul, Quan, Antonoglou and Silver (2016), "Prioritized Experience Replay",
section 3.3 and Appendix B.2.1 (the sum-tree).

>>> tree = SumTree(4)
>>> tree.update([0, 1, 2, 3], [1.0, 2.0, 3.0, 4.0])
>>> tree.total, tree.nodes[2:4].tolist()  # the root, then the sums of (1, 2) and (3, 4)
(10.0, [3.0, 7.0])
>>> tree.find([0.0, 0.99, 1.0, 5.99, 6.0, 9.99]).tolist()  # prefix sums 1, 3, 6, 10
[0, 0, 1, 2, 3, 3]
>>> minimum = MinTree(4)
>>> minimum.update([0, 1, 2, 3], [1.0, 2.0, 3.0, 4.0])
>>> minimum.minimum
1.0
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from rlcore.validation import check_integer

__all__ = ["PENDING_LIMIT", "MinTree", "SumTree", "tree_bytes"]

#: Leaf writes that may wait for their ancestors before the tree brings them up to date.
PENDING_LIMIT = 1024


def _leaf_count(capacity: int) -> int:
    """L: the least power of two >= capacity."""
    return 1 << (capacity - 1).bit_length()


def tree_bytes(capacity: int) -> int:
    """Bytes of one tree over ``capacity`` leaves: 2L float64 nodes."""
    return 2 * _leaf_count(capacity) * np.dtype(np.float64).itemsize


class _BinaryTree:
    """The shared structure; subclasses name the combining function and the empty value."""

    combine: ClassVar[Callable[..., Any]]
    """The NumPy ufunc that makes a node from its two children."""
    _empty: ClassVar[float]

    def __init__(self, capacity: int) -> None:
        self.capacity = check_integer(capacity, "capacity", minimum=1)
        self.leaf_offset = _leaf_count(self.capacity)
        self.depth = self.leaf_offset.bit_length() - 1
        self.nodes = np.full(2 * self.leaf_offset, self._empty, dtype=np.float64)
        self._pending: list[int] = []

    @property
    def leaves(self) -> np.ndarray:
        """The ``capacity`` leaves, (capacity,) float64 (a view: do not write into it)."""
        return self.nodes[self.leaf_offset : self.leaf_offset + self.capacity]

    def _check_indices(self, indices: Any) -> np.ndarray:
        array = np.asarray(indices, dtype=np.int64).reshape(-1)
        if array.size and (array.min() < 0 or array.max() >= self.capacity):
            bad = array[(array < 0) | (array >= self.capacity)][0]
            raise ValueError(f"leaf index {int(bad)} is outside [0, {self.capacity})")
        return array

    def update(self, indices: Any, values: Any) -> None:
        """Set leaves ``indices`` to ``values`` and recompute their ancestors, level by level.

        Of repeated indices, the last one's value wins.
        """
        indices = self._check_indices(indices)
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), indices.shape)
        if indices.size > 1:  # keep the last occurrence of each index
            unique, last = np.unique(indices[::-1], return_index=True)
            indices, values = unique, values[::-1][last]
        self.nodes[indices + self.leaf_offset] = values
        self._refresh(indices + self.leaf_offset)

    def write(self, index: int, value: float) -> None:
        """Set one leaf now and its ancestors at the next read (or after PENDING_LIMIT)."""
        self.nodes[self.leaf_offset + index] = value
        self._pending.append(self.leaf_offset + index)
        if len(self._pending) >= PENDING_LIMIT:
            self.flush()

    def flush(self) -> None:
        """Bring the ancestors of every written leaf up to date."""
        if self._pending:
            nodes = np.unique(np.asarray(self._pending, dtype=np.int64))
            self._pending.clear()
            self._refresh(nodes)

    def assign(self, values: Any) -> None:
        """Set the first ``len(values)`` leaves, empty the rest, rebuild every internal node.

        The tree is the same, bit for bit, as leaf-by-leaf updates to those leaves give.
        """
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.size > self.capacity:
            raise ValueError(f"{values.size} leaves for a tree of {self.capacity}")
        self.nodes[self.leaf_offset :] = self._empty
        self.nodes[self.leaf_offset : self.leaf_offset + values.size] = values
        self.rebuild()

    def rebuild(self) -> None:
        """Recompute every internal node from the leaves."""
        self._pending.clear()
        width = self.leaf_offset
        while width > 1:
            half = width // 2
            children = self.nodes[width : 2 * width]
            self.nodes[half:width] = self.combine(children[0::2], children[1::2])
            width = half

    def _refresh(self, nodes: np.ndarray) -> None:
        """Recompute the ancestors of the leaf nodes ``nodes``, one level at a time.

        A parent listed twice (two siblings changed) is computed twice from the same children,
        which writes the same value: no need to remove repeats level by level.
        """
        combine, tree = self.combine, self.nodes
        nodes = nodes.copy()
        for _ in range(self.depth):
            nodes >>= 1
            children = nodes << 1
            tree[nodes] = combine(tree[children], tree[children + 1])

    @property
    def root(self) -> float:
        """The combination of every leaf."""
        self.flush()
        return float(self.nodes[1])


class SumTree(_BinaryTree):
    """Each internal node the sum of its children; :meth:`find` inverts the prefix sums.

    Shapes: ``leaves`` (capacity,); :meth:`find` (n,) -> (n,).
    """

    combine = np.add
    _empty = 0.0

    @property
    def total(self) -> float:
        """The sum of the leaves."""
        return self.root

    def find(self, prefix_sums: Any) -> np.ndarray:
        """The leaf i with sum(leaves[:i]) <= u < sum(leaves[:i + 1]) of each u, (n,) int64.

        ``prefix_sums`` in [0, total); all n descents go down together, level by level.

        The leaf found always has a positive value: a descent that rounding leads into an
        empty subtree (a u at or just past the total) is redone turning right only into
        positive sums, so it lands on the last positive leaf, never on an empty one.
        """
        if self.root <= 0.0:
            raise ValueError(f"cannot search a sum-tree whose total is {self.root}")
        remaining = np.array(prefix_sums, dtype=np.float64).reshape(-1)
        leaves = self._descend(remaining.copy(), guarded=False)
        empty = self.nodes[leaves + self.leaf_offset] <= 0.0
        if empty.any():  # rounding led into an empty subtree: redo those, turning right only
            leaves[empty] = self._descend(remaining[empty], guarded=True)  # into positive sums
        return leaves

    def _descend(self, remaining: np.ndarray, *, guarded: bool) -> np.ndarray:
        tree = self.nodes
        nodes = np.ones(remaining.shape, dtype=np.int64)
        for _ in range(self.depth):
            nodes <<= 1  # the left children
            left_sums = tree[nodes]
            right = remaining >= left_sums
            if guarded:
                right &= tree[nodes + 1] > 0.0
            remaining -= left_sums * right  # x * True is x, x * False is 0: exact
            nodes += right
        return nodes - self.leaf_offset


class MinTree(_BinaryTree):
    """Each internal node the minimum of its children (empty leaves hold +inf)."""

    combine = np.minimum
    _empty = float("inf")

    @property
    def minimum(self) -> float:
        """The least leaf (+inf when every leaf is empty)."""
        return self.root
