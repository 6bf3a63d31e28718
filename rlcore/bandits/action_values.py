"""Agents that act on sample-average value estimates: epsilon-greedy, explore-then-commit, softmax.

Each keeps ``Q(a)``, the sample average of arm ``a``'s rewards (see
:class:`~rlcore.bandits.estimates.ArmEstimates`), and breaks ties between equal estimates
with a random priority order of the arms drawn once from its seed.

>>> from rlcore.envs.bandits import BernoulliBandit
>>> bandit, agent = BernoulliBandit([0.1, 0.9], seed=0), ExploreThenCommit(2, explore_steps=20)
>>> for _ in range(30):
...     arm = agent.select()
...     agent.update(arm, bandit.pull(arm))
>>> agent.committed_arm, agent.estimates.counts
(1, [10, 20])
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from rlcore.bandits.batched import BatchedEpsilonGreedy, BatchedExploreThenCommit
from rlcore.bandits.config import EpsilonGreedyConfig, ExploreThenCommitConfig, SoftmaxConfig
from rlcore.bandits.estimates import ArmEstimates, tie_break_order
from rlcore.bandits.persistence import SavableAgent
from rlcore.schedules import SCHEDULE_TYPES, Schedule
from rlcore.seeding import generator_from_state, generator_state, make_rng
from rlcore.validation import check_integer, check_number

__all__ = ["EpsilonGreedy", "ExploreThenCommit", "Softmax"]

Rate = float | Schedule | Callable[[int], float]
"""A number, an rlcore schedule, or a function of the round (the number of updates so far)."""


class _ValueAgent(SavableAgent):
    """Shared parts: estimates, tie-break order, exploration generator, save and load."""

    def __init__(self, num_arms: int, seed: int, config: Any, settings: dict[str, Any]) -> None:
        super().__init__(num_arms, seed=seed, config=config, settings=settings)
        self.explore_rng = make_rng(self.seed)
        self.arm_order = tie_break_order(self.num_arms, self.explore_rng)
        estimates = {
            name: getattr(self.config, name)
            for name in ("initial_value", "step_size")
            if hasattr(self.config, name)
        }
        self.estimates = ArmEstimates(self.num_arms, **estimates)

    def greedy_arm(self) -> int:
        """Return argmax_a Q(a), ties broken by the agent's priority order."""
        return max(self.arm_order, key=self.estimates.values.__getitem__)

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Fold ``reward`` from ``arm`` into its estimate Q(arm)."""
        if not 0 <= arm < self.num_arms:
            check_integer(arm, "arm", 0, self.num_arms - 1)
        self.estimates.update(arm, reward)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The counts, values and priority order; the exploration generator's state."""
        arrays = {**self.estimates.arrays(), "arm_order": np.array(self.arm_order, np.int64)}
        return arrays, {"explore_rng": generator_state(self.explore_rng)}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.estimates.restore(arrays)
        self.arm_order = [int(arm) for arm in arrays["arm_order"]]
        self.explore_rng = generator_from_state(metadata["explore_rng"])


def _rate_now(rate: Any, turn: int, name: str, *, low_open: bool = False) -> float:
    """The value of a schedule or a function of the round at ``turn`` (a function is checked)."""
    value = rate(turn)
    if isinstance(rate, SCHEDULE_TYPES):
        return float(value)
    high = None if low_open else 1.0
    return check_number(value, name, low=0.0, high=high, low_open=low_open)


class EpsilonGreedy(_ValueAgent):
    """Epsilon-greedy: explore uniformly with probability epsilon_t, else pull argmax_a Q(a).

    ``epsilon`` is a number in [0, 1], a schedule (:mod:`rlcore.schedules`) or a function
    ``epsilon(t)`` of the number of updates ``t`` so far (an agent holding a plain function
    cannot be saved). One uniform ``u`` decides both: if ``u < epsilon`` the arm is
    ``floor(K u / epsilon)`` (uniform given ``u < epsilon``). Settings and their defaults:
    :class:`~rlcore.bandits.EpsilonGreedyConfig` (``epsilon`` may also be given as the
    second positional argument). Reference: Sutton and Barto, *Reinforcement Learning: An
    Introduction* (2018), section 2.2.
    """

    config_class: ClassVar[type[Any]] = EpsilonGreedyConfig
    config: EpsilonGreedyConfig

    def __init__(
        self,
        num_arms: int,
        epsilon: Rate | None = None,
        *,
        seed: int = 0,
        config: EpsilonGreedyConfig | None = None,
        **settings: Any,
    ) -> None:
        if epsilon is not None:
            settings["epsilon"] = epsilon
        super().__init__(num_arms, seed, config, settings)

    def select(self, context: object = None) -> int:
        """Return the arm to pull this round."""
        epsilon = self.config.epsilon
        if callable(epsilon):
            epsilon = _rate_now(epsilon, self.estimates.total, "epsilon")
        uniform = self.explore_rng.random()
        if uniform < epsilon:
            return min(int(uniform / epsilon * self.num_arms), self.num_arms - 1)
        return max(self.arm_order, key=self.estimates.values.__getitem__)

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedEpsilonGreedy:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedEpsilonGreedy(
            self.num_arms, num_seeds, rng, self.config.epsilon, self.estimates.initial_value,
            self.estimates.step_size,
        )


class ExploreThenCommit(_ValueAgent):
    """The chapter's explore-then-commit: explore for ``explore_steps`` turns, then exploit.

    Turn ``t < explore_steps`` pulls arm ``order[t mod K]`` (round robin in the agent's random
    priority order, so each arm is pulled once per K turns); afterwards the agent commits
    for good to ``argmax_a Q(a)`` of the exploration's sample averages. Settings:
    :class:`~rlcore.bandits.ExploreThenCommitConfig` (``explore_steps`` may also be given as
    the second positional argument). Reference: Lattimore and Szepesvári, *Bandit
    Algorithms* (2020), chapter 6.
    """

    config_class: ClassVar[type[Any]] = ExploreThenCommitConfig
    config: ExploreThenCommitConfig

    def __init__(
        self,
        num_arms: int,
        explore_steps: int | None = None,
        *,
        seed: int = 0,
        config: ExploreThenCommitConfig | None = None,
        **settings: Any,
    ) -> None:
        if explore_steps is not None:
            settings["explore_steps"] = explore_steps
        super().__init__(num_arms, seed, config, settings)
        self.committed_arm: int | None = None

    def select(self, context: object = None) -> int:
        """Return the exploration turn's arm, or the committed arm after exploration."""
        turn = self.estimates.total
        if turn < self.config.explore_steps:
            return self.arm_order[turn % self.num_arms]
        if self.committed_arm is None:
            self.committed_arm = self.greedy_arm()
        return self.committed_arm

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedExploreThenCommit:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedExploreThenCommit(self.num_arms, num_seeds, rng, self.config.explore_steps)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The estimates' state and the committed arm."""
        arrays, metadata = super().state()
        return arrays, {**metadata, "committed_arm": self.committed_arm}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        super().restore(arrays, metadata)
        committed = metadata["committed_arm"]
        if committed is not None:
            committed = check_integer(committed, "committed_arm", 0, self.num_arms - 1)
        self.committed_arm = committed


class Softmax(_ValueAgent):
    """Softmax (Boltzmann) exploration: pull ``a`` with probability proportional to exp(Q(a)/tau).

    ``temperature`` tau > 0 is a number, a schedule or a function ``tau(t)`` of the number
    of updates. Settings and their defaults: :class:`~rlcore.bandits.SoftmaxConfig`
    (``temperature`` may also be given as the second positional argument). Reference:
    Sutton and Barto (2018), section 2.8; Kuleshov and Precup (2014).
    """

    config_class: ClassVar[type[Any]] = SoftmaxConfig
    config: SoftmaxConfig

    def __init__(
        self,
        num_arms: int,
        temperature: Rate | None = None,
        *,
        seed: int = 0,
        config: SoftmaxConfig | None = None,
        **settings: Any,
    ) -> None:
        if temperature is not None:
            settings["temperature"] = temperature
        super().__init__(num_arms, seed, config, settings)

    def select(self, context: object = None) -> int:
        """Draw this round's arm from the Boltzmann distribution over Q."""
        temperature = self.config.temperature
        if callable(temperature):
            temperature = _rate_now(temperature, self.estimates.total, "temperature",
                                    low_open=True)
        values = self.estimates.values
        top = max(values)
        weights = [math.exp((value - top) / temperature) for value in values]
        threshold = self.explore_rng.random() * sum(weights)
        for arm, weight in enumerate(weights):
            threshold -= weight
            if threshold < 0.0:
                return arm
        return self.greedy_arm()  # only reached through rounding at the very top
