"""One configuration dataclass per bandit agent: its hyperparameters, declared once.

The number of arms (and LinUCB's ``dimension``) are not settings but the problem's sizes:
they stay the agents' constructor arguments. Everything else an agent is tuned by lives
here, and the rest is derived (see :mod:`rlcore.configuration`): the constructors' keywords
(``KLUCB(10, exploration=3.0)`` is ``KLUCB(10, config=KLUCBConfig(exploration=3.0))``), the
registry's rows, the experiment files' keys, the command line's options and the saved
files' configuration.

>>> EpsilonGreedyConfig(epsilon=0.05).epsilon
0.05
>>> EpsilonGreedyConfig(epsilon=1.5)
Traceback (most recent call last):
...
ValueError: epsilon must be a number in [0, 1]; got 1.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rlcore.schedules import SCHEDULE_TYPES, Schedule, as_schedule
from rlcore.validation import check_integer, check_number, check_probability

__all__ = [
    "EpsilonGreedyConfig",
    "ExploreThenCommitConfig",
    "GaussianThompsonSamplingConfig",
    "KLUCBConfig",
    "LinUCBConfig",
    "LinearThompsonSamplingConfig",
    "SoftmaxConfig",
    "ThompsonSamplingConfig",
    "UCB1Config",
]


def _positive(value: Any, name: str) -> float:
    return check_number(value, name, low=0.0, low_open=True)


def _rate(value: Any, name: str, low: float, high: float, *, low_open: bool = False) -> None:
    """A number or schedule whose values lie in the range, or a function of the round.

    A plain function (``lambda t: ...``) is taken as it is and checked at each call; an
    agent holding one cannot be saved.
    """
    if isinstance(value, SCHEDULE_TYPES):
        schedule = as_schedule(value, name, low, high)
        if low_open and schedule.bounds()[0] <= low:
            raise ValueError(f"{name} must stay above {low:g}; got {value!r}")
    elif not callable(value):
        bound = None if math.isinf(high) else high
        check_number(value, name, low=low, high=bound, low_open=low_open)


def _step_size(value: Any) -> None:
    if value is not None:
        check_probability(value, "step_size")


@dataclass(frozen=True)
class EpsilonGreedyConfig:
    """Epsilon-greedy's settings (:class:`~rlcore.bandits.EpsilonGreedy`)."""

    epsilon: float | Schedule = 0.1
    """Chance of a uniformly random arm; a number in [0, 1] or a schedule of the round."""
    initial_value: float = 0.0
    """Q(a) before arm a's first pull (optimistic when high)."""
    step_size: float | None = None
    """alpha of Q <- Q + alpha (r - Q); None: the sample average, alpha = 1 / n."""

    def __post_init__(self) -> None:
        _rate(self.epsilon, "epsilon", 0.0, 1.0)
        check_number(self.initial_value, "initial_value")
        _step_size(self.step_size)


@dataclass(frozen=True)
class ExploreThenCommitConfig:
    """Explore-then-commit's settings (:class:`~rlcore.bandits.ExploreThenCommit`)."""

    explore_steps: int = 100
    """Turns of round-robin exploration before committing to the best sample average."""

    def __post_init__(self) -> None:
        check_integer(self.explore_steps, "explore_steps", minimum=0)


@dataclass(frozen=True)
class SoftmaxConfig:
    """Softmax (Boltzmann) exploration's settings (:class:`~rlcore.bandits.Softmax`)."""

    temperature: float | Schedule = 0.1
    """tau > 0 of P(a) proportional to exp(Q(a) / tau); a number or a schedule of the round."""
    initial_value: float = 0.0
    """Q(a) before arm a's first pull."""
    step_size: float | None = None
    """alpha of Q <- Q + alpha (r - Q); None: the sample average, alpha = 1 / n."""

    def __post_init__(self) -> None:
        _rate(self.temperature, "temperature", 0.0, math.inf, low_open=True)
        check_number(self.initial_value, "initial_value")
        _step_size(self.step_size)


@dataclass(frozen=True)
class UCB1Config:
    """UCB1 has no setting: its index is Q(a) + sqrt(2 ln t / n_a) (Auer et al., 2002)."""


@dataclass(frozen=True)
class KLUCBConfig:
    """KL-UCB's settings (:class:`~rlcore.bandits.KLUCB`)."""

    exploration: float = 0.0
    """c of the level log t + c log log t (Garivier and Cappe: 0 in practice, 3 in theory)."""

    def __post_init__(self) -> None:
        check_number(self.exploration, "exploration", low=0.0)


@dataclass(frozen=True)
class ThompsonSamplingConfig:
    """Beta-Bernoulli Thompson sampling's prior (:class:`~rlcore.bandits.ThompsonSampling`)."""

    prior_successes: float = 1.0
    """alpha of each arm's Beta(alpha, beta) prior (1 and 1: the uniform prior)."""
    prior_failures: float = 1.0
    """beta of each arm's Beta(alpha, beta) prior."""

    def __post_init__(self) -> None:
        _positive(self.prior_successes, "prior_successes")
        _positive(self.prior_failures, "prior_failures")


@dataclass(frozen=True)
class GaussianThompsonSamplingConfig:
    """The noise and prior of :class:`~rlcore.bandits.GaussianThompsonSampling`."""

    reward_std: float = 1.0
    """The known standard deviation of the reward noise."""
    prior_mean: float = 0.0
    """Mean of each arm's Gaussian prior on its mean reward."""
    prior_std: float = 10.0
    """Standard deviation of that prior (wide: the prior weighs little)."""

    def __post_init__(self) -> None:
        _positive(self.reward_std, "reward_std")
        check_number(self.prior_mean, "prior_mean")
        _positive(self.prior_std, "prior_std")


@dataclass(frozen=True)
class LinUCBConfig:
    """LinUCB's settings (:class:`~rlcore.bandits.LinUCB`; Li et al., 2010)."""

    alpha: float = 1.0
    """Width of the confidence bonus alpha sqrt(x^T A_a^-1 x)."""
    regularization: float = 1.0
    """lambda of the ridge regression A_a = lambda I + sum x x^T."""

    def __post_init__(self) -> None:
        check_number(self.alpha, "alpha", low=0.0)
        _positive(self.regularization, "regularization")


@dataclass(frozen=True)
class LinearThompsonSamplingConfig:
    """Linear Thompson sampling's settings (:class:`~rlcore.bandits.LinearThompsonSampling`)."""

    scale: float = 0.1
    """v, the posterior's scale: theta~_a ~ N(theta_a, v^2 A_a^-1)."""
    regularization: float = 1.0
    """lambda of the ridge regression A_a = lambda I + sum x x^T."""

    def __post_init__(self) -> None:
        _positive(self.scale, "scale")
        _positive(self.regularization, "regularization")

