"""Exact metrics against an MDP's solution: the gap of a policy and the error of a Q-table.

Both are computed exactly (policy evaluation on the true model), not by Monte Carlo.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from rlcore.mdp import Solution, TabularMDP, policy_evaluation, value_iteration

__all__ = ["DENSE_STATES", "ExactReference", "optimality_gap", "value_error"]

#: The most states for which deterministic policies are evaluated by batched dense solves.
DENSE_STATES = 3000
#: Entries of the (K, S, S) systems solved in one call at most (64 MB of float64).
SOLVE_ENTRIES = 8_000_000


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
        """V^pi(s0) = sum_s initial(s) V^pi(s), exactly.

        A deterministic policy (S,) of a model within :meth:`policy_values`' reach is
        evaluated by it, so the two agree bit for bit.
        """
        array = np.asarray(policy)
        if array.ndim == 1 and self._batched():
            return float(self.policy_values(array[None])[0])
        return float(self.mdp.initial @ policy_evaluation(self.mdp, policy))

    def policy_values(self, policies: Any) -> np.ndarray:
        """V^pi(s0) of K deterministic policies (K, S) at once: (K,), exactly.

        For S <= :data:`DENSE_STATES` and gamma < 1, one batched ``np.linalg.solve`` of the
        systems (I - gamma P_pi) V = R_pi on the dense model, terminal rows and columns
        zeroed as :func:`rlcore.mdp.policy_evaluation` does, each policy's V^pi(s0) taken
        as ``initial @ V`` alone: every value is bit for bit the one the policy gets alone
        (``policy_value``), whatever K and whatever else is in the batch. Other models
        evaluate the policies one at a time with ``policy_evaluation``.
        """
        mdp = self.mdp
        array = np.asarray(policies)
        if array.ndim != 2 or array.shape[1] != mdp.num_states:
            raise ValueError(
                f"policies must have shape (K, {mdp.num_states}); got {array.shape}"
            )
        if not self._batched():
            return np.array([self.policy_value(policy) for policy in array], dtype=np.float64)
        if array.size and (
            not np.issubdtype(array.dtype, np.integer)
            or array.min() < 0 or array.max() >= mdp.num_actions
        ):  # fmt: skip
            raise ValueError(
                f"policies must hold actions in 0..{mdp.num_actions - 1}; got {array!r}"
            )
        num_states = mdp.num_states
        chunk = max(1, SOLVE_ENTRIES // (num_states * num_states))
        values = np.empty(array.shape[0])
        for start in range(0, array.shape[0], chunk):
            part = array[start : start + chunk].astype(np.intp)
            for index, state_values in enumerate(self._solve(part), start):
                values[index] = float(mdp.initial @ state_values)
        return values

    def _batched(self) -> bool:
        return self.mdp.num_states <= DENSE_STATES and self.mdp.gamma < 1.0

    def _solve(self, policies: np.ndarray) -> np.ndarray:
        """V^pi (K, S) of checked policies: policy_evaluation's arithmetic, batched."""
        mdp = self.mdp
        num_states, num_actions = mdp.num_states, mdp.num_actions
        states = np.arange(num_states)
        keep = (~mdp.terminal).astype(np.float64)
        rows = states * num_actions + policies  # (K, S)
        matrix = mdp.transition_matrix
        if sp.issparse(matrix):
            gathered = matrix[rows.ravel()].toarray().reshape(*rows.shape, num_states)
        else:
            gathered = np.asarray(matrix)[rows]
        transitions = gathered * keep[:, None] * keep[None, :]
        rewards = mdp.rewards[states, policies] * keep
        system = np.eye(num_states) - mdp.gamma * transitions
        return np.linalg.solve(system, rewards[..., None])[..., 0]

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
