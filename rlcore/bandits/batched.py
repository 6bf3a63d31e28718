"""Vectorised agents: one agent per seed, all seeds of a round as one NumPy operation.

Each class is the array twin of an online agent: state of shape (N, K) for N seeds and K
arms, ``select(turn) -> arms`` of shape (N,) and ``update(rewards)`` for the arms just
selected. They follow the online agents' rules exactly (same index formulas, same random
tie-break by a per-seed priority order of the arms, drawn the same way), so a batched run's
results are identical in distribution to N single runs; only the random streams differ.
Build them through an online agent's ``batched(num_seeds, rng)`` and run them with
:func:`rlcore.bandits.runner.run_bandit_batch`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rlcore.bandits.bounds import kl_ucb_indices

__all__ = [
    "BatchedAgent",
    "BatchedEpsilonGreedy",
    "BatchedExploreThenCommit",
    "BatchedKLUCB",
    "BatchedThompsonSampling",
    "BatchedUCB1",
]


class BatchedAgent:
    """Shared state: counts and sample averages per (seed, priority slot), and the arm order.

    Column ``j`` of ``counts``/``values`` belongs to arm ``arm_order[n, j]`` of seed ``n``, so
    an ``argmax`` over columns (first maximum wins) breaks ties by the priority order.
    """

    def __init__(
        self, num_arms: int, num_seeds: int, rng: np.random.Generator,
        initial_value: float = 0.0, step_size: float | None = None,
    ) -> None:
        self.num_arms, self.num_seeds, self.rng = num_arms, num_seeds, rng
        ordered = np.tile(np.arange(num_arms), (num_seeds, 1))
        self.arm_order = rng.permuted(ordered, axis=1)
        self._order_flat = self.arm_order.reshape(-1)
        self._row_offsets = np.arange(num_seeds) * num_arms
        self.counts = np.zeros((num_seeds, num_arms))
        self.values = np.full((num_seeds, num_arms), float(initial_value))
        self.step_size = step_size
        self._flat = self._row_offsets.copy()

    def _choose(self, slots: np.ndarray) -> np.ndarray:
        self._flat = self._row_offsets + slots
        return self._order_flat[self._flat]

    def _round_robin(self, turn: int) -> np.ndarray:
        return self._choose(np.full(self.num_seeds, turn % self.num_arms))

    def update(self, rewards: np.ndarray) -> None:
        """Fold one reward per seed into the estimates of the arms just selected."""
        flat = self._flat
        counts, values = self.counts.reshape(-1), self.values.reshape(-1)
        counts[flat] += 1.0
        alpha = self.step_size if self.step_size is not None else 1.0 / counts[flat]
        values[flat] += alpha * (rewards - values[flat])


class BatchedEpsilonGreedy(BatchedAgent):
    """Array twin of :class:`~rlcore.bandits.action_values.EpsilonGreedy`."""

    def __init__(
        self, num_arms: int, num_seeds: int, rng: np.random.Generator,
        epsilon: float | Callable[[int], float], initial_value: float = 0.0,
        step_size: float | None = None,
    ) -> None:
        super().__init__(num_arms, num_seeds, rng, initial_value, step_size)
        self.epsilon = epsilon

    def select(self, turn: int) -> np.ndarray:
        """Return each seed's arm for this turn, shape (N,)."""
        epsilon = self.epsilon(turn) if callable(self.epsilon) else self.epsilon
        slots = self.values.argmax(axis=1)
        if epsilon > 0.0:
            uniforms = self.rng.random(self.num_seeds)
            explore = uniforms < epsilon
            random_slots = np.minimum((uniforms * (self.num_arms / epsilon)).astype(np.intp),
                                      self.num_arms - 1)
            slots = np.where(explore, random_slots, slots)
        return self._choose(slots)


class BatchedExploreThenCommit(BatchedAgent):
    """Array twin of :class:`~rlcore.bandits.action_values.ExploreThenCommit`."""

    def __init__(
        self, num_arms: int, num_seeds: int, rng: np.random.Generator, explore_steps: int
    ) -> None:
        super().__init__(num_arms, num_seeds, rng)
        self.explore_steps = explore_steps
        self.committed_slots: np.ndarray | None = None

    def select(self, turn: int) -> np.ndarray:
        """Return each seed's arm for this turn, shape (N,)."""
        if turn < self.explore_steps:
            return self._round_robin(turn)
        if self.committed_slots is None:
            self.committed_slots = self.values.argmax(axis=1)
        return self._choose(self.committed_slots)


class BatchedUCB1(BatchedAgent):
    """Array twin of :class:`~rlcore.bandits.ucb.UCB1`: Q(a) + sqrt(2 log t) / sqrt(n_a)."""

    def __init__(self, num_arms: int, num_seeds: int, rng: np.random.Generator) -> None:
        super().__init__(num_arms, num_seeds, rng)
        self.inverse_root_counts = np.zeros((num_seeds, num_arms))

    def select(self, turn: int) -> np.ndarray:
        """Return each seed's arm for this turn, shape (N,)."""
        if turn < self.num_arms:
            return self._round_robin(turn)
        bonus = math.sqrt(2.0 * math.log(turn))
        indices = self.values + bonus * self.inverse_root_counts
        return self._choose(indices.argmax(axis=1))

    def update(self, rewards: np.ndarray) -> None:
        """Fold the rewards into the estimates and refresh 1 / sqrt(n_a)."""
        super().update(rewards)
        flat = self._flat
        self.inverse_root_counts.reshape(-1)[flat] = 1.0 / np.sqrt(self.counts.reshape(-1)[flat])


class BatchedKLUCB(BatchedAgent):
    """Array twin of :class:`~rlcore.bandits.ucb.KLUCB` (vectorised Newton iterations)."""

    def __init__(
        self, num_arms: int, num_seeds: int, rng: np.random.Generator, exploration: float
    ) -> None:
        super().__init__(num_arms, num_seeds, rng)
        self.exploration = exploration

    def select(self, turn: int) -> np.ndarray:
        """Return each seed's arm for this turn, shape (N,)."""
        if turn < self.num_arms:
            return self._round_robin(turn)
        threshold = math.log(turn)
        if self.exploration and turn > math.e:
            threshold += self.exploration * math.log(math.log(turn))
        indices = kl_ucb_indices(self.values, self.counts, threshold)
        return self._choose(indices.argmax(axis=1))


class BatchedThompsonSampling:
    """Array twin of :class:`~rlcore.bandits.thompson.ThompsonSampling` (Beta-Bernoulli)."""

    def __init__(
        self, num_arms: int, num_seeds: int, rng: np.random.Generator,
        prior_successes: float = 1.0, prior_failures: float = 1.0,
    ) -> None:
        self.num_arms, self.num_seeds, self.rng = num_arms, num_seeds, rng
        self.successes = np.full((num_seeds, num_arms), float(prior_successes))
        self.failures = np.full((num_seeds, num_arms), float(prior_failures))
        self._row_offsets = np.arange(num_seeds) * num_arms
        self._flat = self._row_offsets.copy()

    def select(self, turn: int) -> np.ndarray:
        """Draw theta ~ Beta(successes, failures) per seed and arm; return each seed's argmax."""
        arms = self.rng.beta(self.successes, self.failures).argmax(axis=1)
        self._flat = self._row_offsets + arms
        return arms

    def update(self, rewards: np.ndarray) -> None:
        """Add each reward in [0, 1] to its arm's successes and 1 - reward to its failures."""
        flat = self._flat
        self.successes.reshape(-1)[flat] += rewards
        self.failures.reshape(-1)[flat] += 1.0 - rewards
