"""Thompson sampling: pull each arm with the posterior probability that it is the best.

Each round draws one sample theta_a from every arm's posterior and pulls argmax_a theta_a.

>>> agent = ThompsonSampling(2, seed=3)
>>> for _ in range(50):
...     agent.update(1, 1.0)
>>> agent.posterior_means().round(3).tolist()
[0.5, 0.981]
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from rlcore.bandits.batched import BatchedThompsonSampling
from rlcore.bandits.config import GaussianThompsonSamplingConfig, ThompsonSamplingConfig
from rlcore.bandits.persistence import SavableAgent
from rlcore.seeding import generator_from_state, generator_state, make_rng
from rlcore.validation import check_integer

__all__ = ["GaussianThompsonSampling", "ThompsonSampling"]


class ThompsonSampling(SavableAgent):
    """Beta-Bernoulli Thompson sampling for rewards in [0, 1].

    Arm ``a``'s posterior is Beta(alpha_a, beta_a), starting at the prior
    (``prior_successes``, ``prior_failures``; their defaults, in
    :class:`~rlcore.bandits.ThompsonSamplingConfig`, are the uniform prior). A reward ``r``
    updates ``alpha_a <- alpha_a + r`` and ``beta_a <- beta_a + 1 - r`` (exact for 0/1
    rewards). Reference: Thompson (1933); Agrawal and Goyal, "Analysis of Thompson sampling
    for the multi-armed bandit problem", COLT 2012.
    """

    config_class: ClassVar[type[Any]] = ThompsonSamplingConfig
    config: ThompsonSamplingConfig

    def __init__(
        self,
        num_arms: int,
        *,
        seed: int = 0,
        config: ThompsonSamplingConfig | None = None,
        **settings: Any,
    ) -> None:
        super().__init__(num_arms, seed=seed, config=config, settings=settings)
        self.posterior_rng = make_rng(self.seed)
        self.successes = [float(self.config.prior_successes)] * self.num_arms
        self.failures = [float(self.config.prior_failures)] * self.num_arms

    def select(self, context: object = None) -> int:
        """Draw theta_a ~ Beta(alpha_a, beta_a) for every arm and return argmax_a theta_a."""
        beta = self.posterior_rng.beta
        samples = [beta(a, b) for a, b in zip(self.successes, self.failures, strict=False)]
        return max(range(self.num_arms), key=samples.__getitem__)

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Add ``reward`` (in [0, 1]) to the arm's successes and ``1 - reward`` to its failures."""
        if not 0 <= arm < self.num_arms:
            check_integer(arm, "arm", 0, self.num_arms - 1)
        if not 0.0 <= reward <= 1.0:
            raise ValueError(f"ThompsonSampling needs rewards in [0, 1]; got {reward!r}")
        self.successes[arm] += reward
        self.failures[arm] += 1.0 - reward

    def posterior_means(self) -> np.ndarray:
        """Return each arm's posterior mean alpha / (alpha + beta), shape (K,)."""
        successes, failures = np.array(self.successes), np.array(self.failures)
        return successes / (successes + failures)

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedThompsonSampling:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedThompsonSampling(
            self.num_arms, num_seeds, rng, self.config.prior_successes, self.config.prior_failures
        )

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The posterior parameters and the sampling generator's state."""
        arrays = {"successes": np.array(self.successes), "failures": np.array(self.failures)}
        return arrays, {"posterior_rng": generator_state(self.posterior_rng)}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.successes = [float(value) for value in arrays["successes"]]
        self.failures = [float(value) for value in arrays["failures"]]
        self.posterior_rng = generator_from_state(metadata["posterior_rng"])


class GaussianThompsonSampling(SavableAgent):
    """Thompson sampling for real-valued rewards with Gaussian noise of known ``reward_std``.

    Arm ``a``'s mean has prior N(prior_mean, prior_std^2); after ``n_a`` rewards summing to
    ``S_a`` its posterior is N(m_a, s_a^2) with precision ``1/s_a^2 = 1/prior_std^2 +
    n_a/reward_std^2`` and ``m_a = s_a^2 (prior_mean/prior_std^2 + S_a/reward_std^2)``.
    Settings and their defaults: :class:`~rlcore.bandits.GaussianThompsonSamplingConfig`.
    Reference: Agrawal and Goyal, "Further optimal regret bounds for Thompson sampling",
    AISTATS 2013.
    """

    config_class: ClassVar[type[Any]] = GaussianThompsonSamplingConfig
    config: GaussianThompsonSamplingConfig

    def __init__(
        self,
        num_arms: int,
        *,
        seed: int = 0,
        config: GaussianThompsonSamplingConfig | None = None,
        **settings: Any,
    ) -> None:
        super().__init__(num_arms, seed=seed, config=config, settings=settings)
        self.posterior_rng = make_rng(self.seed)
        self.counts = np.zeros(self.num_arms)
        self.reward_sums = np.zeros(self.num_arms)

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """Return each arm's posterior mean and standard deviation, shapes (K,) and (K,)."""
        config = self.config
        precision = config.prior_std**-2 + self.counts / config.reward_std**2
        variance = 1.0 / precision
        weighted = (
            config.prior_mean / config.prior_std**2 + self.reward_sums / config.reward_std**2
        )
        mean = variance * weighted
        return mean, np.sqrt(variance)

    def select(self, context: object = None) -> int:
        """Draw each arm's mean from its posterior and return the argmax."""
        mean, std = self.posterior()
        return int(np.argmax(mean + std * self.posterior_rng.standard_normal(self.num_arms)))

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Add one real-valued ``reward`` from ``arm`` to its count and sum."""
        if not 0 <= arm < self.num_arms:
            check_integer(arm, "arm", 0, self.num_arms - 1)
        if not math.isfinite(reward):
            raise ValueError(f"reward must be finite; got {reward!r}")
        self.counts[arm] += 1.0
        self.reward_sums[arm] += reward

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The counts, reward sums and the sampling generator's state."""
        arrays = {"counts": self.counts, "reward_sums": self.reward_sums}
        return arrays, {"posterior_rng": generator_state(self.posterior_rng)}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.counts = arrays["counts"].astype(float)
        self.reward_sums = arrays["reward_sums"].astype(float)
        self.posterior_rng = generator_from_state(metadata["posterior_rng"])
