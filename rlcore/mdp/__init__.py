"""Finite MDPs and their exact solutions.

>>> import numpy as np
>>> from rlcore.mdp import TabularMDP, value_iteration
>>> # One state, one action paying 1 forever: V* = 1 / (1 - gamma) = 10.
>>> solution = value_iteration(TabularMDP(np.ones((1, 1, 1)), np.ones((1, 1)), gamma=0.9))
>>> round(float(solution.values[0]), 6), solution.converged
(10.0, True)
"""

from rlcore.mdp.model import TabularMDP
from rlcore.mdp.solvers import (
    FiniteHorizonSolution,
    Solution,
    backward_induction,
    greedy_policy,
    policy_evaluation,
    policy_iteration,
    q_from_values,
    value_iteration,
)

__all__ = [
    "FiniteHorizonSolution",
    "Solution",
    "TabularMDP",
    "backward_induction",
    "greedy_policy",
    "policy_evaluation",
    "policy_iteration",
    "q_from_values",
    "value_iteration",
]
