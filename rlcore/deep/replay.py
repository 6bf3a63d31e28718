"""The replay buffer: the sliding window of the k most recent experiences (Definition 41).

Storage is preallocated NumPy arrays of ``capacity`` rows, its size computed before
anything is allocated and refused over ``memory_limit`` bytes. ``add`` writes row
``position`` and advances it modulo the capacity, so the buffer always holds exactly the
``min(added, capacity)`` most recent experiences (s, a, r, s', terminated) and never more.
``sample(n)`` draws n rows uniformly with replacement, from its own generator.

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

from rlcore.seeding import SeedLike, generator_from_state, generator_state, make_rng
from rlcore.validation import check_integer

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


def _space_layout(space: Any) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """(shape, dtype) of one stored item of a Discrete (int64 index) or Box (float32) space."""
    if isinstance(space, gym.spaces.Discrete):
        return (), np.dtype(np.int64)
    if isinstance(space, gym.spaces.Box):
        return tuple(int(n) for n in space.shape), np.dtype(np.float32)
    raise ValueError(f"unsupported space {space}: the replay buffer stores Discrete or Box items")


class ReplayBuffer:
    """The sliding window of the ``capacity`` most recent transitions, sampled uniformly.

    Args:
        capacity: k, the number of experiences kept.
        seed: seed of the sampling generator (``replay_rng``).
        observation_shape, observation_dtype, action_shape, action_dtype: the layout of one
            item; when omitted, taken from the first ``add`` (storage is allocated then).
        memory_limit: refuse (ValueError) storage larger than this many bytes.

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
    ) -> None:
        self.capacity = check_integer(capacity, "capacity", minimum=1)
        self.memory_limit = int(memory_limit)
        self.replay_rng = make_rng(seed)
        self.position = 0
        self.size = 0
        self.storage: dict[str, np.ndarray] = {}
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
    ) -> int:
        """Bytes of storage for ``capacity`` items: 2 observations, action, reward, flag."""
        observation = int(np.prod(observation_shape)) * np.dtype(observation_dtype).itemsize
        action = int(np.prod(action_shape)) * np.dtype(action_dtype).itemsize
        return capacity * (2 * observation + action + 4 + 4)

    def _allocate(
        self,
        observation_shape: tuple[int, ...],
        observation_dtype: np.dtype[Any],
        action_shape: tuple[int, ...],
        action_dtype: np.dtype[Any],
    ) -> None:
        needed = self.memory_bytes(
            self.capacity, observation_shape, observation_dtype, action_shape, action_dtype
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
        self.position = (row + 1) % self.capacity
        if self.size < self.capacity:
            self.size += 1

    def __len__(self) -> int:
        return self.size

    def sample_indices(self, count: int) -> np.ndarray:
        """``count`` row indices drawn uniformly (with replacement) from the filled rows."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return self.replay_rng.integers(0, self.size, size=count)

    def sample(self, batch_size: int) -> ReplayBatch:
        """N = ``batch_size`` experiences drawn uniformly with replacement (copies)."""
        rows = self.sample_indices(check_integer(batch_size, "batch_size", minimum=1))
        return ReplayBatch(**{name: self.storage[name][rows] for name in FIELDS})

    # -- checkpoints ------------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """The filled rows of every field (for saving)."""
        return {name: array[: self.size] for name, array in self.storage.items()}

    def state_metadata(self) -> dict[str, Any]:
        """Position, size, capacity and the sampling generator's state (JSON-able)."""
        return {
            "capacity": self.capacity,
            "position": self.position,
            "size": self.size,
            "replay_rng": generator_state(self.replay_rng),
        }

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
        self.replay_rng = generator_from_state(metadata["replay_rng"])
