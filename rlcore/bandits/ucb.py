"""Optimism in the face of uncertainty: UCB1 and KL-UCB.

Both pull every arm once (in the agent's random priority order), then the arm with the
highest upper confidence index; ``t`` is the number of pulls so far and ``n_a`` arm ``a``'s.

>>> round(ucb1_index(0.5, 10, 100), 6)            # 0.5 + sqrt(2 ln(100) / 10)
1.459705
>>> agent = UCB1(3)
>>> agent.select() == agent.arm_order[0]   # untried arms first, in priority order
True
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from rlcore.bandits.batched import BatchedKLUCB, BatchedUCB1
from rlcore.bandits.bounds import kl_ucb_index
from rlcore.bandits.config import KLUCBConfig, UCB1Config
from rlcore.bandits.estimates import ArmEstimates, tie_break_order
from rlcore.bandits.persistence import SavableAgent
from rlcore.seeding import make_rng
from rlcore.validation import check_integer

__all__ = ["KLUCB", "UCB1", "ucb1_index"]

_TIE = 1e-10  # KL-UCB indices this close count as tied (Newton's tolerance is far finer)


def ucb1_index(mean: float, count: int, total: int) -> float:
    """Return UCB1's index ``mean + sqrt(2 ln(total) / count)`` (infinite for an unpulled arm)."""
    if count <= 0:
        return math.inf
    return mean + math.sqrt(2.0 * math.log(total) / count)


class _IndexAgent(SavableAgent):
    """Shared parts of the index policies: estimates, priority order, save and load."""

    def __init__(self, num_arms: int, seed: int, config: Any, settings: dict[str, Any]) -> None:
        super().__init__(num_arms, seed=seed, config=config, settings=settings)
        self.arm_order = tie_break_order(self.num_arms, make_rng(self.seed))
        self.estimates = ArmEstimates(self.num_arms)

    def _untried_arm(self) -> int | None:
        """Return the first arm in priority order that was never pulled, if any."""
        if self.estimates.total >= self.num_arms:
            return None
        counts = self.estimates.counts
        for arm in self.arm_order:
            if counts[arm] == 0:
                return arm
        return None

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Fold ``reward`` from ``arm`` into its count and sample average."""
        if not 0 <= arm < self.num_arms:
            check_integer(arm, "arm", 0, self.num_arms - 1)
        self.estimates.update(arm, reward)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The counts, values and priority order (nothing random after construction)."""
        arrays = {**self.estimates.arrays(), "arm_order": np.array(self.arm_order, np.int64)}
        return arrays, {}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.estimates.restore(arrays)
        self.arm_order = [int(arm) for arm in arrays["arm_order"]]


class UCB1(_IndexAgent):
    """UCB1: pull argmax_a Q(a) + sqrt(2 ln t / n_a).

    It has no setting (:class:`~rlcore.bandits.UCB1Config` is empty). Reference: Auer,
    Cesa-Bianchi and Fischer, "Finite-time analysis of the multiarmed bandit problem",
    Machine Learning 47 (2002).
    """

    config_class: ClassVar[type[Any]] = UCB1Config
    config: UCB1Config

    def __init__(
        self, num_arms: int, *, seed: int = 0, config: UCB1Config | None = None, **settings: Any
    ) -> None:
        super().__init__(num_arms, seed, config, settings)
        self._inverse_root_counts = [0.0] * self.num_arms

    def select(self, context: object = None) -> int:
        """Return the untried arm, or the arm with the highest UCB1 index."""
        estimates = self.estimates
        if estimates.total < self.num_arms:
            untried = self._untried_arm()
            if untried is not None:
                return untried
        bonus = math.sqrt(2.0 * math.log(estimates.total))
        values, inverse_roots = estimates.values, self._inverse_root_counts
        best_arm, best_index = -1, -math.inf
        for arm in self.arm_order:
            index = values[arm] + bonus * inverse_roots[arm]
            if index > best_index:
                best_arm, best_index = arm, index
        return best_arm

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Fold ``reward`` from ``arm`` into its estimate and its confidence width."""
        super().update(arm, reward)
        self._inverse_root_counts[arm] = 1.0 / math.sqrt(self.estimates.counts[arm])

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedUCB1:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedUCB1(self.num_arms, num_seeds, rng)

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave, and the confidence widths."""
        super().restore(arrays, metadata)
        counts = self.estimates.counts
        self._inverse_root_counts = [1.0 / math.sqrt(n) if n else 0.0 for n in counts]


class KLUCB(_IndexAgent):
    """KL-UCB for rewards in [0, 1]: pull the arm with the largest KL upper confidence bound.

    That is the arm maximising

    ``u_a = max{q in [Q(a), 1] : n_a kl(Q(a), q) <= log t + c log log t}``,

    with ``kl`` the Bernoulli divergence and ``c`` = ``exploration`` (settings and their
    defaults: :class:`~rlcore.bandits.KLUCBConfig`). Each arm's index is concave and
    increasing in the level, so its index from an earlier round plus the tangent there bounds
    it from above; only arms whose bound beats the best index found so far are recomputed
    (exactly, by Newton's method started from that bound), which is about one arm per round.
    Reference: Garivier and Cappé,
    "The KL-UCB algorithm for bounded stochastic bandits and beyond", COLT 2011.
    """

    config_class: ClassVar[type[Any]] = KLUCBConfig
    config: KLUCBConfig

    def __init__(
        self, num_arms: int, *, seed: int = 0, config: KLUCBConfig | None = None, **settings: Any
    ) -> None:
        super().__init__(num_arms, seed, config, settings)
        self._forget_indices()

    def _forget_indices(self) -> None:
        # Cached index q0 at level L0 and slope dq/dL there, per arm. The index is concave
        # in the level, so q0 + slope (L - L0) bounds it from above at any later level L.
        self._cached_indices = [math.inf] * self.num_arms
        self._cached_slopes = [0.0] * self.num_arms
        self._cached_levels = [0.0] * self.num_arms
        self._rank = [0] * (self.num_arms + 1)  # position in the priority order, per arm
        for position, arm in enumerate(self.arm_order):
            self._rank[arm] = position
        self._rank[-1] = self.num_arms  # the "no arm yet" sentinel (-1) ranks last

    def threshold(self) -> float:
        """Return the confidence level ``log t + c log log t`` for this round."""
        total = self.estimates.total
        level = math.log(total)
        exploration = self.config.exploration
        if exploration and total > math.e:
            level += exploration * math.log(math.log(total))
        return level

    def _index(self, arm: int, level: float, start: float) -> float:
        """Compute arm's exact index at ``level`` and refresh its cached tangent bound."""
        mean, count = self.estimates.values[arm], self.estimates.counts[arm]
        index = kl_ucb_index(mean, count, level, start=start)
        gap = index - mean
        slope = index * (1.0 - index) / (count * gap) if gap > 1e-9 else math.inf
        self._cached_indices[arm], self._cached_slopes[arm] = index, slope
        self._cached_levels[arm] = level
        return index

    def select(self, context: object = None) -> int:
        """Return the untried arm, or the arm with the highest KL-UCB index."""
        if self.estimates.total < self.num_arms:
            untried = self._untried_arm()
            if untried is not None:
                return untried
        level = self.threshold()
        indices, slopes, levels = self._cached_indices, self._cached_slopes, self._cached_levels
        bounds = [indices[arm] + slopes[arm] * (level - levels[arm]) + 1e-12
                  for arm in range(self.num_arms)]
        best_arm, best_index, rank = -1, -math.inf, self._rank
        for arm in sorted(self.arm_order, key=bounds.__getitem__, reverse=True):
            bound = bounds[arm]
            if bound < best_index - _TIE:
                break  # every remaining arm's index is below the best one found
            index = self._index(arm, level, bound if bound < 1.0 else 1.0 - 1e-15)
            if index > best_index + _TIE or (
                index >= best_index - _TIE and rank[arm] < rank[best_arm]
            ):
                best_arm, best_index = arm, max(index, best_index)
        return best_arm

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Fold ``reward`` from ``arm`` into its estimate; its cached index is dropped."""
        super().update(arm, reward)
        self._cached_indices[arm] = math.inf

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave; the cached indices are recomputed."""
        super().restore(arrays, metadata)
        self._forget_indices()

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedKLUCB:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedKLUCB(self.num_arms, num_seeds, rng, self.config.exploration)
