"""Exact metrics against an MDP's solution: the gap of a policy and the error of a Q-table.

Both are computed exactly (policy evaluation on the true model), not by Monte Carlo.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlcore.mdp import Solution, TabularMDP, policy_evaluation, value_iteration

__all__ = ["ExactReference", "optimality_gap", "value_error"]


class ExactReference:
    """An MDP with its optimal solution, solved once, for repeated exact scoring.

    Args:
        mdp: the true MDP.
        tol: value-iteration tolerance of the reference solution.

    """

    def __init__(self, mdp: TabularMDP, *, tol: float = 1e-10) -> None:
        self.mdp = mdp
        self.solution: Solution = value_iteration(mdp, tol=tol)
        self.optimal_start_value = float(mdp.initial @ self.solution.values)

    def policy_value(self, policy: Any) -> float:
        """V^pi(s0) = sum_s initial(s) V^pi(s), exactly."""
        return float(self.mdp.initial @ policy_evaluation(self.mdp, policy))

    def gap(self, policy: Any) -> float:
        """V*(s0) - V^pi(s0) >= 0 (up to the reference's tolerance)."""
        return self.optimal_start_value - self.policy_value(policy)

    def value_error(self, q_values: Any) -> float:
        """Max over non-terminal s and all a of |Q(s, a) - Q*(s, a)|."""
        array = np.asarray(q_values, dtype=np.float64)
        expected = self.solution.q_values.shape
        if array.shape != expected:
            raise ValueError(f"q_values has shape {array.shape}; expected {expected}")
        live = ~self.mdp.terminal
        return float(np.max(np.abs(array[live] - self.solution.q_values[live]), initial=0.0))


def optimality_gap(mdp: TabularMDP, policy: Any) -> float:
    """V*(s0) - V^pi(s0) for a deterministic (S,) or stochastic (S, A) policy, exactly.

    s0 is drawn from ``mdp.initial``, so this is the expected gap from the start.

    >>> from rlcore.envs import hallway_mdp
    >>> round(optimality_gap(hallway_mdp(), [0, 1, 1, 1, 0]), 6)  # left at s0: 729 - 1
    728.0
    """
    return ExactReference(mdp).gap(policy)


def value_error(mdp: TabularMDP, q_values: Any) -> float:
    """||Q - Q*||_inf over the non-terminal states, exactly.

    >>> from rlcore.envs import hallway_mdp
    >>> round(value_error(hallway_mdp(), [[0.0, 0.0]] * 5), 6)  # Q*(d, right) = 1000
    1000.0
    """
    return ExactReference(mdp).value_error(q_values)
