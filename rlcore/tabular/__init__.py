"""Tabular learners: Q-learning, SARSA, expected SARSA; exploration, schedules, stopping rules.

>>> from rlcore.envs import HallwayEnv
>>> agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9, epsilon=0.5, seed=0)
>>> agent.learn(200).policy()[:4].tolist()
[1, 1, 1, 1]
"""

from rlcore.budget import StoppingRules, StopReason
from rlcore.exploration import EpsilonGreedy, Greedy, Softmax, greedy_action
from rlcore.schedules import (
    Constant,
    Exponential,
    Linear,
    VisitCount,
    parse_schedule,
)
from rlcore.tabular.batched import BatchedResult, run_batched
from rlcore.tabular.config import (
    ExpectedSarsaConfig,
    QLearningConfig,
    SarsaConfig,
    TabularConfig,
)
from rlcore.tabular.learners import LEARNERS, ExpectedSarsa, QLearning, Sarsa, TabularLearner
from rlcore.tabular.updates import (
    expected_sarsa_update,
    q_learning_update,
    sarsa_update,
    td_update,
)

__all__ = [
    "LEARNERS",
    "BatchedResult",
    "Constant",
    "EpsilonGreedy",
    "ExpectedSarsa",
    "ExpectedSarsaConfig",
    "Exponential",
    "Greedy",
    "Linear",
    "QLearning",
    "QLearningConfig",
    "Sarsa",
    "SarsaConfig",
    "Softmax",
    "StopReason",
    "StoppingRules",
    "TabularConfig",
    "TabularLearner",
    "VisitCount",
    "expected_sarsa_update",
    "greedy_action",
    "parse_schedule",
    "q_learning_update",
    "run_batched",
    "sarsa_update",
    "td_update",
]
