"""Policy search: stochastic policies P(a | s; theta), finite differences and REINFORCE.

>>> import gymnasium as gym
>>> from rlcore.policy_search import FiniteDifference
>>> learner = FiniteDifference(gym.make("CartPole-v1"), "linear_softmax", seed=0)
>>> learner.episodes_per_gradient  # (P + 1) * m = (5 * 2 + 1) * 2
22
>>> learner.config.policy, learner.config.episodes_per_estimate
('linear_softmax', 2)

``MLPSoftmaxPolicy`` needs torch and is imported only when it is first used.
"""

from __future__ import annotations

from typing import Any

from rlcore.policy_search.baselines import LinearValueBaseline, RunningMeanBaseline
from rlcore.policy_search.batched import BatchedReinforce
from rlcore.policy_search.config import FiniteDifferenceConfig, ReinforceConfig
from rlcore.policy_search.finite_difference import (
    FiniteDifference,
    finite_difference_gradient,
    gradient_from_returns,
    perturbations,
)
from rlcore.policy_search.linear import LinearGaussianPolicy, LinearSoftmaxPolicy
from rlcore.policy_search.loop import (
    EpisodeLearner,
    LoopProgress,
    PolicySearchLearner,
    discounted_returns,
)
from rlcore.policy_search.policies import (
    POLICIES,
    Policy,
    TabularSoftmaxPolicy,
    make_policy,
    policy_class,
)
from rlcore.policy_search.reinforce import Episode, Reinforce, reinforce_gradient

__all__ = [
    "LEARNERS",
    "POLICIES",
    "BatchedReinforce",
    "Episode",
    "EpisodeLearner",
    "FiniteDifference",
    "FiniteDifferenceConfig",
    "LinearGaussianPolicy",
    "LinearSoftmaxPolicy",
    "LinearValueBaseline",
    "LoopProgress",
    "MLPSoftmaxPolicy",
    "Policy",
    "PolicySearchLearner",
    "Reinforce",
    "ReinforceConfig",
    "RunningMeanBaseline",
    "TabularSoftmaxPolicy",
    "discounted_returns",
    "finite_difference_gradient",
    "gradient_from_returns",
    "make_policy",
    "perturbations",
    "policy_class",
    "reinforce_gradient",
]

LEARNERS: dict[str, type[PolicySearchLearner]] = {
    "finite-difference": FiniteDifference,
    "reinforce": Reinforce,
}
"""Command-line name -> learner class."""


def __getattr__(name: str) -> Any:
    """Import the torch policy on first use, so that this package works without torch."""
    if name == "MLPSoftmaxPolicy":
        from rlcore.policy_search.mlp import MLPSoftmaxPolicy

        return MLPSoftmaxPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
