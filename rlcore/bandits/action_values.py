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
from typing import Any

import numpy as np

from rlcore.bandits.batched import BatchedEpsilonGreedy, BatchedExploreThenCommit
from rlcore.bandits.estimates import ArmEstimates, tie_break_order
from rlcore.bandits.persistence import SavableAgent
from rlcore.bandits.validation import (
    Schedule,
    check_arm,
    check_integer,
    check_num_arms,
    check_positive,
    check_probability,
    check_schedule,
)
from rlcore.seeding import generator_from_state, generator_state, make_rng

__all__ = ["EpsilonGreedy", "ExploreThenCommit", "Softmax"]


class _ValueAgent(SavableAgent):
    """Shared parts: estimates, tie-break order, exploration generator, save and load."""

    def __init__(
        self, num_arms: int, initial_value: float, step_size: float | None, seed: int
    ) -> None:
        self.num_arms = check_num_arms(num_arms)
        if step_size is not None:
            check_probability("step_size", step_size)
        self.seed = seed
        self.explore_rng = make_rng(seed)
        self.arm_order = tie_break_order(self.num_arms, self.explore_rng)
        self.estimates = ArmEstimates(
            self.num_arms, initial_value=float(initial_value), step_size=step_size
        )

    def greedy_arm(self) -> int:
        """Return argmax_a Q(a), ties broken by the agent's priority order."""
        return max(self.arm_order, key=self.estimates.values.__getitem__)

    def update(self, arm: int, reward: float, context: object = None) -> None:
        """Fold ``reward`` from ``arm`` into its estimate Q(arm)."""
        if not 0 <= arm < self.num_arms:
            check_arm(arm, self.num_arms)
        self.estimates.update(arm, reward)

    def _base_config(self) -> dict[str, Any]:
        return {
            "num_arms": self.num_arms,
            "initial_value": self.estimates.initial_value,
            "step_size": self.estimates.step_size,
            "seed": self.seed,
        }

    def _state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = {**self.estimates.arrays(), "arm_order": np.array(self.arm_order, np.int64)}
        return arrays, {"explore_rng": generator_state(self.explore_rng)}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self.estimates.restore(arrays)
        self.arm_order = [int(arm) for arm in arrays["arm_order"]]
        self.explore_rng = generator_from_state(metadata["explore_rng"])


def _schedule_config(name: str, schedule: Schedule) -> float:
    if callable(schedule):
        raise TypeError(
            f"an agent with a callable {name} schedule cannot be saved; got {schedule!r}"
        )
    return schedule


class EpsilonGreedy(_ValueAgent):
    """Epsilon-greedy: explore uniformly with probability epsilon_t, else pull argmax_a Q(a).

    ``epsilon`` is a number in [0, 1] or a schedule ``epsilon(t)`` of the number of updates
    ``t`` so far. One uniform ``u`` decides both: if ``u < epsilon`` the arm is
    ``floor(K u / epsilon)`` (uniform given ``u < epsilon``). Reference: Sutton and Barto,
    *Reinforcement Learning: An Introduction* (2018), section 2.2.
    """

    def __init__(
        self,
        num_arms: int,
        epsilon: Schedule = 0.1,
        *,
        initial_value: float = 0.0,
        step_size: float | None = None,
        seed: int = 0,
    ) -> None:
        self.epsilon = check_schedule("epsilon", epsilon, check_probability)
        super().__init__(num_arms, initial_value, step_size, seed)

    def select(self, context: object = None) -> int:
        """Return the arm to pull this round."""
        epsilon = self.epsilon
        if callable(epsilon):
            epsilon = check_probability("epsilon", epsilon(self.estimates.total))
        uniform = self.explore_rng.random()
        if uniform < epsilon:
            return min(int(uniform / epsilon * self.num_arms), self.num_arms - 1)
        return max(self.arm_order, key=self.estimates.values.__getitem__)

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedEpsilonGreedy:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedEpsilonGreedy(
            self.num_arms, num_seeds, rng, self.epsilon, self.estimates.initial_value,
            self.estimates.step_size,
        )

    def _config(self) -> dict[str, Any]:
        return {**self._base_config(), "epsilon": _schedule_config("epsilon", self.epsilon)}


class ExploreThenCommit(_ValueAgent):
    """The chapter's explore-then-commit: explore for ``explore_steps`` turns, then exploit.

    Turn ``t < explore_steps`` pulls arm ``order[t mod K]`` (round robin in the agent's random
    priority order, so each arm is pulled once per K turns); afterwards the agent commits
    for good to ``argmax_a Q(a)`` of the exploration's sample averages. Reference: Lattimore
    and Szepesvári, *Bandit Algorithms* (2020), chapter 6.
    """

    def __init__(self, num_arms: int, explore_steps: int, *, seed: int = 0) -> None:
        self.explore_steps = check_integer("explore_steps", explore_steps, minimum=0)
        self.committed_arm: int | None = None
        super().__init__(num_arms, 0.0, None, seed)

    def select(self, context: object = None) -> int:
        """Return the exploration turn's arm, or the committed arm after exploration."""
        turn = self.estimates.total
        if turn < self.explore_steps:
            return self.arm_order[turn % self.num_arms]
        if self.committed_arm is None:
            self.committed_arm = self.greedy_arm()
        return self.committed_arm

    def batched(self, num_seeds: int, rng: np.random.Generator) -> BatchedExploreThenCommit:
        """Return a fresh copy of this agent for ``num_seeds`` seeds at once, as arrays."""
        return BatchedExploreThenCommit(self.num_arms, num_seeds, rng, self.explore_steps)

    def _config(self) -> dict[str, Any]:
        return {"num_arms": self.num_arms, "explore_steps": self.explore_steps, "seed": self.seed}

    def _state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays, metadata = super()._state()
        return arrays, {**metadata, "committed_arm": self.committed_arm}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        super()._restore(arrays, metadata)
        self.committed_arm = metadata["committed_arm"]


class Softmax(_ValueAgent):
    """Softmax (Boltzmann) exploration: pull ``a`` with probability proportional to exp(Q(a)/tau).

    ``temperature`` tau > 0 is a number or a schedule ``tau(t)`` of the number of updates.
    Reference: Sutton and Barto (2018), section 2.8; Kuleshov and Precup (2014).
    """

    def __init__(
        self,
        num_arms: int,
        temperature: Schedule = 0.1,
        *,
        initial_value: float = 0.0,
        step_size: float | None = None,
        seed: int = 0,
    ) -> None:
        self.temperature = check_schedule("temperature", temperature, check_positive)
        super().__init__(num_arms, initial_value, step_size, seed)

    def select(self, context: object = None) -> int:
        """Draw this round's arm from the Boltzmann distribution over Q."""
        temperature = self.temperature
        if callable(temperature):
            temperature = check_positive("temperature", temperature(self.estimates.total))
        values = self.estimates.values
        top = max(values)
        weights = [math.exp((value - top) / temperature) for value in values]
        threshold = self.explore_rng.random() * sum(weights)
        for arm, weight in enumerate(weights):
            threshold -= weight
            if threshold < 0.0:
                return arm
        return self.greedy_arm()  # only reached through rounding at the very top

    def _config(self) -> dict[str, Any]:
        config = self._base_config()
        return {**config, "temperature": _schedule_config("temperature", self.temperature)}
