"""The replay buffer: the sliding window of the k most recent experiences (Definition 41).

Storage is preallocated NumPy arrays of ``capacity`` rows, its size computed before
anything is allocated and refused over ``memory_limit`` bytes. ``add`` writes row
``position`` and advances it modulo the capacity, so the buffer always holds exactly the
``min(added, capacity)`` most recent experiences (s, a, r, s', terminated) and never more.
``sample(n)`` draws n rows uniformly with replacement, from its own generator.

With ``prioritized=True`` it is proportional prioritized replay (Schaul, Quan, Antonoglou
and Silver, 2016, section 3.3 and Algorithm 1): row i is drawn with probability

    P(i) = p_i^alpha / sum_k p_k^alpha,  p_i = |delta_i| + eps

(:meth:`ReplayBuffer.update_priorities` after each gradient step on the rows drawn), n rows
at a time stratified as in the paper (the total split into n equal segments, one uniform
draw in each), through a sum-tree over the ``capacity`` rows (:mod:`rlcore.deep.sumtree`).
A new experience gets the largest priority set so far (1 before any), so that it is replayed
at least once soon; overwriting the oldest row replaces its priority too. The importance-
sampling weights w_i = (N P(i))^-beta are divided by their largest value over the whole
window, max_k (N P(k))^-beta (the row of least priority, kept by a min-tree), so that
w_i = (min_k p_k^alpha / p_i^alpha)^beta <= 1: a row's weight depends on its own priority
and the window, never on which other rows share its batch.

Shapes: ``observations`` and ``next_observations`` (n, *observation_shape), ``actions``
(n, *action_shape), ``rewards`` and ``terminated`` (n,).

>>> buffer = ReplayBuffer(3, seed=0)
>>> for t in range(5):
...     buffer.add(t, 0, float(t), t + 1, False)
>>> len(buffer), sorted(buffer.storage["observations"].tolist())
(3, [2, 3, 4])
>>> buffer.sample(4).rewards.shape
(4,)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.deep.sumtree import MinTree, SumTree, tree_bytes
from rlcore.seeding import SeedLike, generator_from_state, generator_state, make_rng
from rlcore.validation import check_integer, check_number

__all__ = ["DEFAULT_MEMORY_LIMIT", "FIELDS", "ReplayBatch", "ReplayBuffer"]

#: Default memory budget of a buffer's storage: 1 GiB.
DEFAULT_MEMORY_LIMIT = 2**30

#: The stored fields, in order.
FIELDS = ("observations", "actions", "rewards", "next_observations", "terminated")


@dataclass(frozen=True)
class ReplayBatch:
    """n sampled experiences; every array's first axis is n."""

    observations: np.ndarray
    """s: (n, *observation_shape)."""
    actions: np.ndarray
    """a: (n, *action_shape)."""
    rewards: np.ndarray
    """r: (n,) float32."""
    next_observations: np.ndarray
    """s': (n, *observation_shape)."""
    terminated: np.ndarray
    """1.0 where s' is terminal (no bootstrap), else 0.0: (n,) float32."""
    indices: np.ndarray | None = None
    """The rows drawn, (n,) int64 (to pass to :meth:`ReplayBuffer.update_priorities`)."""
    weights: np.ndarray | None = None
    """Importance-sampling weights w_i, (n,) float32: all 1 for uniform replay."""


def _space_layout(space: Any) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """(shape, dtype) of one stored item of a Discrete (int64 index) or Box (float32) space."""
    if isinstance(space, gym.spaces.Discrete):
        return (), np.dtype(np.int64)
    if isinstance(space, gym.spaces.Box):
        return tuple(int(n) for n in space.shape), np.dtype(np.float32)
    raise ValueError(f"unsupported space {space}: the replay buffer stores Discrete or Box items")


class ReplayBuffer:
    """The sliding window of the ``capacity`` most recent transitions.

    Sampled uniformly, or with ``prioritized=True`` in proportion to p_i^alpha (Schaul et
    al., 2016).

    Args:
        capacity: k, the number of experiences kept.
        seed: seed of the sampling generator (``replay_rng``).
        observation_shape, observation_dtype, action_shape, action_dtype: the layout of one
            item; when omitted, taken from the first ``add`` (storage is allocated then).
        memory_limit: refuse (ValueError) storage larger than this many bytes (the
            priorities' trees included).
        prioritized: proportional prioritized replay (see the module docstring).
        alpha: the exponent of the priorities, in [0, 1] (0 samples uniformly).
        eps: added to |delta| so that no priority is 0 (> 0).

    >>> buffer = ReplayBuffer(3, seed=0, prioritized=True, alpha=1.0, eps=1.0)
    >>> for t in range(3):
    ...     buffer.add(t, 0, 0.0, t + 1, False)
    >>> buffer.update_priorities([0, 1, 2], [1.0, 3.0, 7.0])  # p = 2, 4, 8
    >>> buffer.importance_weights([0, 1, 2], beta=0.5).tolist()  # (p_min / p_i)^beta
    [1.0, 0.7071067690849304, 0.5]

    """

    def __init__(
        self,
        capacity: int,
        *,
        seed: SeedLike = 0,
        observation_shape: tuple[int, ...] | None = None,
        observation_dtype: Any = None,
        action_shape: tuple[int, ...] | None = None,
        action_dtype: Any = None,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
        prioritized: bool = False,
        alpha: float = 0.6,
        eps: float = 1e-6,
    ) -> None:
        self.capacity = check_integer(capacity, "capacity", minimum=1)
        self.memory_limit = int(memory_limit)
        if not isinstance(prioritized, bool):
            raise ValueError(f"prioritized must be True or False; got {prioritized!r}")
        self.prioritized = prioritized
        self.alpha = check_number(alpha, "alpha", low=0.0, high=1.0)
        self.eps = check_number(eps, "eps", low=0.0, low_open=True)
        self.replay_rng = make_rng(seed)
        self.position = 0
        self.size = 0
        self.storage: dict[str, np.ndarray] = {}
        self.max_priority = 1.0
        """The largest priority p set so far (1 before any); new rows get it."""
        self.sum_tree: SumTree | None = None
        """p_i^alpha of every row (0 for rows not yet filled); None for uniform replay."""
        self.min_tree: MinTree | None = None
        """The same leaves' minimum (+inf for rows not yet filled), for the weights."""
        if observation_shape is not None and action_shape is not None:
            self._allocate(
                tuple(observation_shape),
                np.dtype(observation_dtype or np.float32),
                tuple(action_shape),
                np.dtype(action_dtype or np.int64),
            )

    @classmethod
    def for_spaces(
        cls, capacity: int, observation_space: Any, action_space: Any, **kwargs: Any
    ) -> ReplayBuffer:
        """A buffer laid out for a Gymnasium env's observation and action spaces."""
        observation_shape, observation_dtype = _space_layout(observation_space)
        action_shape, action_dtype = _space_layout(action_space)
        return cls(
            capacity,
            observation_shape=observation_shape,
            observation_dtype=observation_dtype,
            action_shape=action_shape,
            action_dtype=action_dtype,
            **kwargs,
        )

    @staticmethod
    def memory_bytes(
        capacity: int,
        observation_shape: tuple[int, ...],
        observation_dtype: Any,
        action_shape: tuple[int, ...],
        action_dtype: Any,
        *,
        prioritized: bool = False,
    ) -> int:
        """Bytes of storage for ``capacity`` items: 2 observations, action, reward, flag.

        With ``prioritized``, also the sum-tree and the min-tree (2L float64 nodes each).
        """
        observation = int(np.prod(observation_shape)) * np.dtype(observation_dtype).itemsize
        action = int(np.prod(action_shape)) * np.dtype(action_dtype).itemsize
        trees = 2 * tree_bytes(capacity) if prioritized else 0
        return capacity * (2 * observation + action + 4 + 4) + trees

    def _allocate(
        self,
        observation_shape: tuple[int, ...],
        observation_dtype: np.dtype[Any],
        action_shape: tuple[int, ...],
        action_dtype: np.dtype[Any],
    ) -> None:
        needed = self.memory_bytes(
            self.capacity,
            observation_shape,
            observation_dtype,
            action_shape,
            action_dtype,
            prioritized=self.prioritized,
        )
        if needed > self.memory_limit:
            raise ValueError(
                f"a replay buffer of capacity {self.capacity} needs {needed} bytes "
                f"({needed / 2**20:.1f} MiB), over memory_limit={self.memory_limit} bytes; "
                "lower buffer_size or raise memory_limit"
            )
        k = self.capacity
        self.storage = {
            "observations": np.zeros((k, *observation_shape), dtype=observation_dtype),
            "actions": np.zeros((k, *action_shape), dtype=action_dtype),
            "rewards": np.zeros(k, dtype=np.float32),
            "next_observations": np.zeros((k, *observation_shape), dtype=observation_dtype),
            "terminated": np.zeros(k, dtype=np.float32),
        }
        if self.prioritized:
            self.sum_tree, self.min_tree = SumTree(k), MinTree(k)

    def _allocate_like(self, observation: Any, action: Any) -> None:
        observation_array, action_array = np.asarray(observation), np.asarray(action)
        observation_dtype = (
            np.dtype(np.int64) if observation_array.dtype.kind in "iub" else np.dtype(np.float32)
        )
        action_dtype = (
            np.dtype(np.int64) if action_array.dtype.kind in "iub" else np.dtype(np.float32)
        )
        self._allocate(observation_array.shape, observation_dtype, action_array.shape, action_dtype)

    def add(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> None:
        """Store (s, a, r, s', terminated) over the oldest item once full; O(1)."""
        if not self.storage:
            self._allocate_like(observation, action)
        if not np.isfinite(reward):
            raise ValueError(f"reward {reward!r} is not finite")
        row, storage = self.position, self.storage
        storage["observations"][row] = observation
        storage["actions"][row] = action
        storage["rewards"][row] = reward
        storage["next_observations"][row] = next_observation
        storage["terminated"][row] = terminated
        if self.sum_tree is not None and self.min_tree is not None:
            leaf = self.max_priority**self.alpha  # the new row's priority replaces the old
            self.sum_tree.write(row, leaf)
            self.min_tree.write(row, leaf)
        self.position = (row + 1) % self.capacity
        if self.size < self.capacity:
            self.size += 1

    def __len__(self) -> int:
        return self.size

    def sample_indices(self, count: int) -> np.ndarray:
        """``count`` row indices drawn with replacement from the filled rows, (count,) int64.

        Uniformly, or (prioritized) with P(i) = p_i^alpha / sum_k p_k^alpha, stratified: the
        j-th row is the one at prefix sum u_j = (j + U_j) total / count, U_j uniform on
        [0, 1) from ``replay_rng``.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if self.sum_tree is None:
            return self.replay_rng.integers(0, self.size, size=count)
        segment = self.sum_tree.total / count
        return self.sum_tree.find((np.arange(count) + self.replay_rng.random(count)) * segment)

    def importance_weights(self, indices: Any, beta: float) -> np.ndarray:
        """The importance-sampling weights of rows ``indices``, (n,) float32.

        w_i = (N P(i))^-beta / max_k (N P(k))^-beta = (min_k p_k^alpha / p_i^alpha)^beta,
        the max over the whole window (not the batch). All 1 for uniform replay.
        """
        beta = check_number(beta, "beta", low=0.0, high=1.0)
        rows = self._filled_rows(indices)
        if self.sum_tree is None or self.min_tree is None:
            return np.ones(rows.shape, dtype=np.float32)
        ratios = self.min_tree.minimum / self.sum_tree.leaves[rows]
        return (ratios**beta).astype(np.float32)

    def update_priorities(self, indices: Any, td_errors: Any) -> None:
        """Set p_i = |delta_i| + eps for rows ``indices`` (the last of repeated rows wins).

        The largest p set so far becomes the priority of the rows added from now on.
        """
        if self.sum_tree is None or self.min_tree is None:
            raise ValueError("update_priorities needs a prioritized buffer (prioritized=True)")
        rows = self._filled_rows(indices)
        errors = np.asarray(td_errors, dtype=np.float64).reshape(-1)
        if errors.shape != rows.shape:
            raise ValueError(f"{rows.size} rows but {errors.size} TD errors")
        if not np.isfinite(errors).all():
            bad = float(errors[~np.isfinite(errors)][0])
            raise ValueError(f"TD error {bad!r} is not finite (its priority would be too)")
        priorities = np.abs(errors) + self.eps
        leaves = priorities**self.alpha
        self.sum_tree.update(rows, leaves)
        self.min_tree.update(rows, leaves)
        if priorities.size:
            self.max_priority = max(self.max_priority, float(priorities.max()))

    def _filled_rows(self, indices: Any) -> np.ndarray:
        rows = np.asarray(indices, dtype=np.int64).reshape(-1)
        outside = (rows < 0) | (rows >= self.size)
        if outside.any():
            raise ValueError(f"row {int(rows[outside][0])} is not a filled row of the buffer "
                             f"(it holds {self.size})")
        return rows

    def sample(self, batch_size: int, *, beta: float = 1.0) -> ReplayBatch:
        """N = ``batch_size`` experiences drawn with replacement (copies).

        With their rows and importance-sampling weights (exponent ``beta``; all 1 for
        uniform replay).
        """
        rows = self.sample_indices(check_integer(batch_size, "batch_size", minimum=1))
        return ReplayBatch(
            **{name: self.storage[name][rows] for name in FIELDS},
            indices=rows,
            weights=self.importance_weights(rows, beta),
        )

    # -- checkpoints ------------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every field (for saving).

        With prioritized replay also ``priorities``: the filled rows' p_i^alpha (the
        sum-tree's leaves, float64).
        """
        arrays = {name: array[: self.size] for name, array in self.storage.items()}
        if self.sum_tree is not None:
            arrays["priorities"] = self.sum_tree.leaves[: self.size]
        return arrays

    def state_metadata(self) -> dict[str, Any]:
        """Position, size, capacity and the sampling generator's state (JSON-able).

        With prioritized replay also ``max_priority``.
        """
        metadata: dict[str, Any] = {
            "capacity": self.capacity,
            "position": self.position,
            "size": self.size,
            "replay_rng": generator_state(self.replay_rng),
        }
        if self.prioritized:
            metadata["max_priority"] = self.max_priority
        return metadata

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Refill from :meth:`state_arrays` and :meth:`state_metadata` (same capacity)."""
        if int(metadata["capacity"]) != self.capacity:
            raise ValueError(
                f"saved buffer has capacity {metadata['capacity']}; this one {self.capacity}"
            )
        size, position = metadata["size"], metadata["position"]
        for name, value in (("size", size), ("position", position)):
            check_integer(value, f"the saved buffer's {name}", minimum=0, maximum=self.capacity)
        if not self.storage and size:
            self._allocate_like(arrays["observations"][0], arrays["actions"][0])
        for name in FIELDS:
            expected = (size, *self.storage[name].shape[1:]) if self.storage else (0,)
            if np.shape(arrays[name]) != expected and (size or self.storage):
                raise ValueError(
                    f"saved buffer field {name!r} has shape {np.shape(arrays[name])}; "
                    f"expected {expected}"
                )
            if size:
                self.storage[name][:size] = arrays[name]
        self.size, self.position = size, position
        self._restore_priorities(arrays, metadata)
        self.replay_rng = generator_from_state(metadata["replay_rng"])

    def _restore_priorities(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        saved = "priorities" in arrays or "max_priority" in metadata
        if saved != self.prioritized:
            kind = "prioritized" if saved else "uniform"
            raise ValueError(f"the saved buffer is {kind}; this one is not")
        if not self.prioritized:
            return
        self.max_priority = check_number(
            metadata["max_priority"], "the saved buffer's max_priority", low=0.0, low_open=True
        )
        priorities = np.asarray(arrays["priorities"])
        if priorities.shape != (self.size,) or priorities.dtype.kind != "f":
            raise ValueError(
                f"saved priorities have shape {priorities.shape} and dtype {priorities.dtype}; "
                f"expected ({self.size},) floats"
            )
        if not (np.isfinite(priorities) & (priorities > 0.0)).all():
            bad = float(priorities[~(np.isfinite(priorities) & (priorities > 0.0))][0])
            raise ValueError(f"saved priority {bad!r} is not a positive finite number")
        if self.sum_tree is not None and self.min_tree is not None:
            self.sum_tree.assign(priorities)
            self.min_tree.assign(priorities)
