"""Tabular learners: exploration strategies and schedules (learners to come)."""

from rlcore.tabular.exploration import EpsilonGreedy, Greedy, Softmax, greedy_action
from rlcore.tabular.schedules import (
    Constant,
    Exponential,
    Linear,
    VisitCount,
    parse_schedule,
)

__all__ = [
    "Constant",
    "EpsilonGreedy",
    "Exponential",
    "Greedy",
    "Linear",
    "Softmax",
    "VisitCount",
    "greedy_action",
    "parse_schedule",
]
