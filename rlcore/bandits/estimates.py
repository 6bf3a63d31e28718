"""Per-arm value estimates: pull counts and sample averages (or a constant step size).

The estimate of arm ``a`` after ``n`` pulls with rewards ``r_1..r_n`` is the sample average
``Q(a) = (r_1 + ... + r_n) / n``, kept incrementally as ``Q(a) <- Q(a) + (r - Q(a)) / n``;
with a ``step_size`` alpha it is ``Q(a) <- Q(a) + alpha (r - Q(a))`` instead.

>>> estimates = ArmEstimates(2)
>>> for reward in (1.0, 0.0, 1.0):
...     estimates.update(0, reward)
>>> estimates.counts, [round(value, 4) for value in estimates.values], estimates.total
([3, 0], [0.6667, 0.0], 3)
"""

from __future__ import annotations

import numpy as np

__all__ = ["ArmEstimates", "tie_break_order"]


def tie_break_order(num_arms: int, rng: np.random.Generator) -> list[int]:
    """Return a random priority order of the arms; ties go to the arm that comes first in it.

    Drawn once per agent from its seed, so that ties (frequent early on with 0/1 rewards)
    are broken at random but reproducibly, and the batched runner can do the same per seed.
    """
    return [int(arm) for arm in rng.permutation(num_arms)]


class ArmEstimates:
    """Pull counts ``counts[a]`` and value estimates ``values[a]`` for ``num_arms`` arms."""

    def __init__(
        self, num_arms: int, *, initial_value: float = 0.0, step_size: float | None = None
    ) -> None:
        self.num_arms = num_arms
        self.initial_value = float(initial_value)
        self.step_size = step_size
        self.counts: list[int] = [0] * num_arms
        self.values: list[float] = [self.initial_value] * num_arms
        self.total = 0

    def update(self, arm: int, reward: float) -> None:
        """Fold one ``reward`` from ``arm`` into its count and estimate."""
        count = self.counts[arm] + 1
        self.counts[arm] = count
        self.total += 1
        alpha = self.step_size if self.step_size is not None else 1.0 / count
        self.values[arm] += alpha * (reward - self.values[arm])

    def arrays(self) -> dict[str, np.ndarray]:
        """Return the counts and values as arrays (for saving)."""
        return {
            "counts": np.array(self.counts, dtype=np.int64),
            "values": np.array(self.values, dtype=np.float64),
        }

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Set the counts and values from :meth:`arrays`' output."""
        self.counts = [int(count) for count in arrays["counts"]]
        self.values = [float(value) for value in arrays["values"]]
        self.total = sum(self.counts)

