"""Exact solvers: value iteration, policy iteration, policy evaluation, backward induction.

The chapter's equations, with S states and A actions:

- 13.1, the finite-horizon value: V^H(s) = R(s, pi(s)) + gamma sum_s' T(s, pi(s), s') V^(H-1)(s'),
  V^0 = 0 (gamma = 1 gives the plain sum of rewards);
- 13.2, the Q-value of a value function: Q(s, a) = R(s, a) + gamma sum_s' T(s, a, s') V(s');
- value iteration: V_(k+1)(s) = max_a Q_k(s, a), until V_k is within ``tol`` of V*.

Terminal states are worth 0 and are never bootstrapped from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rlcore.mdp.bellman import (
    BellmanOperator,
    check_policy,
    policy_model,
    reachable_forever,
    trapped_states,
)
from rlcore.mdp.model import TabularMDP
from rlcore.mdp.sweeps import (
    StoppingTest,
    Sweeper,
    SweepRun,
    choose_sweeps,
    gauss_seidel_sweeps,
    progress_bar,
    synchronous_sweeps,
)

__all__ = [
    "FiniteHorizonSolution",
    "Solution",
    "backward_induction",
    "greedy_policy",
    "policy_evaluation",
    "policy_iteration",
    "q_from_values",
    "value_iteration",
]

#: Largest S solved by a dense LU factorisation in policy evaluation.
_DENSE_SOLVE_STATES = 3000
#: Largest S of a sparse MDP solved by a sparse LU factorisation (larger ones: BiCGSTAB).
_SPARSE_SOLVE_STATES = 50_000
#: Smallest S of a sparse MDP that ``value_iteration(sweeps="auto")`` solves by Gauss-Seidel.
GAUSS_SEIDEL_STATES = 100_000


@dataclass(frozen=True)
class Solution:
    """An MDP solved: values V (S,), Q-values (S, A), greedy policy (S,)."""

    values: np.ndarray
    q_values: np.ndarray
    policy: np.ndarray
    iterations: int
    converged: bool


@dataclass(frozen=True)
class FiniteHorizonSolution:
    """Optimal finite-horizon values by backward induction.

    ``values[t]`` is the optimal value at time t, with H - t steps to go (``values[H]`` = 0);
    ``q_values[t]`` and ``policy[t]`` are the Q-values and optimal action at time t.
    Shapes: values (H + 1, S), q_values (H, S, A), policy (H, S).
    """

    values: np.ndarray
    q_values: np.ndarray
    policy: np.ndarray


def _check_positive_int(value: Any, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _check_tol(tol: Any) -> float:
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol > 0 or tol != tol:
        raise ValueError(f"tol must be a positive number; got {tol!r}")
    return float(tol)


def _refuse_divergent(mdp: TabularMDP, solver: str) -> None:
    if mdp.gamma < 1.0:
        return
    trapped = reachable_forever(mdp)
    if trapped.any():
        state = int(np.argmax(trapped))
        raise ValueError(
            f"{solver} needs gamma < 1 here: with gamma = 1 some policy never reaches a terminal "
            f"state from state {state}, so its infinite-horizon value may diverge; use "
            "gamma < 1 or a finite horizon (policy_evaluation(..., horizon=H), backward_induction)"
        )


def _check_values(mdp: TabularMDP, values: Any, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (mdp.num_states,):
        raise ValueError(f"{name} has shape {array.shape}; expected ({mdp.num_states},)")
    if not np.all(np.isfinite(array)):
        state = int(np.argmax(~np.isfinite(array)))
        raise ValueError(f"{name}[{state}] = {array[state]} is not finite")
    return array


def greedy_policy(q_values: Any) -> np.ndarray:
    """Return argmax_a Q(s, a) for each state, ties broken toward the lowest action.

    >>> greedy_policy([[1.0, 2.0], [3.0, 3.0]]).tolist()
    [1, 0]
    """
    array = np.asarray(q_values, dtype=np.float64)
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"q_values must have shape (S, A); got shape {array.shape}")
    if np.isnan(array).any():
        s, a = np.unravel_index(int(np.argmax(np.isnan(array))), array.shape)
        raise ValueError(f"q_values[{s}, {a}] is NaN")
    return np.argmax(array, axis=1)


def q_from_values(mdp: TabularMDP, values: Any) -> np.ndarray:
    """Equation 13.2: Q(s, a) = R(s, a) + gamma sum_s' T(s, a, s') V(s'), shape (S, A).

    Terminal states are worth 0 whatever ``values`` holds there, and their rows are 0.
    """
    array = np.where(mdp.terminal, 0.0, _check_values(mdp, values, "values"))
    backed_up = np.asarray(mdp.transition_matrix @ array).reshape(mdp.num_states, mdp.num_actions)
    q_values = mdp.rewards + mdp.gamma * backed_up
    q_values[mdp.terminal] = 0.0
    return q_values


def value_iteration(
    mdp: TabularMDP,
    *,
    tol: float = 1e-8,
    max_iterations: int = 100_000,
    stopping: Literal["span", "sup"] = "span",
    initial_values: Any = None,
    dtype: Any = np.float64,
    threads: int | None = None,
    sweeps: Literal["auto", "synchronous", "gauss-seidel"] = "auto",
    progress: bool = False,
) -> Solution:
    """Solve ``mdp`` by value iteration: V_(k+1)(s) = max_a [R(s, a) + gamma T V_k (s, a)].

    Stopping (Puterman, *Markov Decision Processes*, 6.6): with d = B V - V for the Bellman
    optimality operator B, l = min d and u = max d, MacQueen's bounds give V* in
    [B V + g l, B V + g u] with g = gamma / (1 - gamma), and the greedy policy of V is
    g (u - l)-optimal. The default ``stopping="span"`` stops when g (u - l) < tol and
    returns the midpoint of the bounds, within tol / 2 of V*; ``"sup"`` stops when
    2 g max|d| < tol and returns B V. Either way, ``converged=True`` means values within
    ``tol`` of V* and a ``tol``-optimal policy. With gamma = 1 (allowed when every policy
    reaches a terminal state) iterations are confirmed by an exact evaluation of the
    greedy policy.

    Sweeps (``sweeps=``): ``"synchronous"`` computes V_(k+1) from V_k alone (one
    matrix-vector product; d is its own difference). ``"gauss-seidel"`` (sparse MDPs)
    updates the states one after another in place, in increasing then decreasing order by
    turns, each reading the values already updated and solving for its own
    self-transition (Puterman 6.3.3), which needs far fewer sweeps on large sparse models;
    each sweep also sums the synchronous B V of the values it starts from, so the stopping
    test above is the same synchronous residual test, and one more synchronous pass gives
    the Q-values returned. ``"auto"`` (default): Gauss-Seidel for sparse MDPs of at least
    GAUSS_SEIDEL_STATES states with gamma < 1, synchronous otherwise.

    ``iterations`` counts the sweeps (all of them, the probe's included; not the one
    synchronous pass that gives a Gauss-Seidel solve its final Q-values).

    Args:
        initial_values: V_0 (S,), e.g. a previous solution, to warm-start; default 0.
        dtype: float64, or float32 to halve the bytes each sweep reads (values then carry
            float32 rounding, about 1e-7 relative).
        threads: threads of a sparse synchronous sweep (see BellmanOperator).
        progress: show a progress bar (tqdm, on stderr) once the solve has taken a second.

    """
    tol = _check_tol(tol)
    max_iterations = _check_positive_int(max_iterations, "max_iterations")
    if stopping not in ("span", "sup"):
        raise ValueError(f"stopping must be 'span' or 'sup'; got {stopping!r}")
    method = _sweep_method(mdp, sweeps)
    _refuse_divergent(mdp, "value_iteration")
    operator = BellmanOperator(mdp, dtype, threads)
    values = np.zeros(mdp.num_states, dtype=operator.dtype)
    if initial_values is not None:
        values[:] = np.where(
            mdp.terminal, 0.0, _check_values(mdp, initial_values, "initial_values")
        )
    test = StoppingTest(mdp.gamma, tol, stopping)
    with progress_bar(progress, tol) as bar:
        if method == "auto":
            sweeper, run, spent = choose_sweeps(operator, values, test, max_iterations, bar)
        else:
            sweeper = gauss_seidel_sweeps if method == "gauss-seidel" else synchronous_sweeps
            run = sweeper(operator, values, test, max_iterations, bar)
            spent = run.sweeps
        return _finish(mdp, operator, sweeper, run, spent, test, max_iterations, bar)


def _finish(
    mdp: TabularMDP,
    operator: BellmanOperator,
    sweeper: Sweeper,
    run: SweepRun,
    spent: int,
    test: StoppingTest,
    max_iterations: int,
    bar: Any,
) -> Solution:
    """Sweep on from ``run`` until the test passes (and, if gamma = 1, is confirmed)."""
    while True:
        if run.passed:
            q_values = operator.q_values(run.values) if run.q_values is None else run.q_values
            if mdp.gamma < 1.0:
                return _solution(mdp, q_values, test.shift(run.low, run.high), spent, True)
            confirmed = _confirm_undiscounted(mdp, q_values, test.tol, spent)
            if isinstance(confirmed, Solution):
                return confirmed
            run.values[:] = confirmed  # go on from the greedy policy's exact values
        if spent >= max_iterations:
            return _solution(mdp, operator.q_values(run.values), 0.0, spent, False)
        run = sweeper(operator, run.values, test, max_iterations - spent, bar)
        spent += run.sweeps


def _sweep_method(mdp: TabularMDP, sweeps: str) -> str:
    """"synchronous", "gauss-seidel" or "auto" (choose by a probe), from ``sweeps``."""
    if sweeps not in ("auto", "synchronous", "gauss-seidel"):
        raise ValueError(
            f"sweeps must be 'auto', 'synchronous' or 'gauss-seidel'; got {sweeps!r}"
        )
    if sweeps == "gauss-seidel" and not mdp.is_sparse:
        raise ValueError("sweeps='gauss-seidel' needs a sparse MDP (scipy.sparse transitions)")
    if sweeps != "auto":
        return sweeps
    if mdp.is_sparse and mdp.num_states >= GAUSS_SEIDEL_STATES and mdp.gamma < 1.0:
        return "auto"
    return "synchronous"


def _solution(
    mdp: TabularMDP, q_values: np.ndarray, shift: float, iterations: int, converged: bool
) -> Solution:
    q_final = np.array(q_values, dtype=np.float64)
    q_final[mdp.terminal] = 0.0
    policy = np.argmax(q_final, axis=1)
    q_final[~mdp.terminal] += shift
    values = q_final.max(axis=1)
    for array in (values, q_final, policy):
        array.flags.writeable = False
    return Solution(values, q_final, policy, iterations, bool(converged))


def _confirm_undiscounted(
    mdp: TabularMDP, q_values: np.ndarray, tol: float, iterations: int
) -> Solution | np.ndarray:
    """With gamma = 1: the exact solution if the greedy policy of Q is optimal, else V^pi."""
    policy = np.argmax(q_values, axis=1)
    exact = _evaluate(mdp, policy)
    q_exact = q_from_values(mdp, exact)
    if float(np.max(q_exact.max(axis=1) - exact)) <= tol * 1e-3:
        return _solution(mdp, q_exact, 0.0, iterations, True)
    return exact


def _evaluate(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """V^pi of a checked policy by a linear solve of (I - gamma P_pi) V = R_pi."""
    transitions, rewards = policy_model(mdp, policy)
    num_states = mdp.num_states
    if mdp.gamma == 1.0:
        trapped = trapped_states(transitions, ~mdp.terminal, 1)
        if trapped.any():
            raise ValueError(
                f"with gamma = 1 this policy never reaches a terminal state from state "
                f"{int(np.argmax(trapped))}, so its value diverges; use gamma < 1 or a horizon"
            )
    if not sp.issparse(transitions) and num_states <= _DENSE_SOLVE_STATES:
        system = np.eye(num_states) - mdp.gamma * transitions
        return np.linalg.solve(system, rewards)
    system = sp.identity(num_states, format="csc") - mdp.gamma * sp.csc_matrix(transitions)
    if num_states <= _SPARSE_SOLVE_STATES:
        return np.asarray(spla.spsolve(system, rewards))
    return _krylov_solve(sp.csr_matrix(system), rewards)


def _krylov_solve(system: sp.csr_matrix, rewards: np.ndarray) -> np.ndarray:
    """Solve (I - gamma P_pi) V = R_pi iteratively: BiCGSTAB, then GMRES from its answer.

    BiCGSTAB can break down (info < 0) on these systems even close to the solution, so the
    answer is judged by its residual, not by the solver's flag: ||(I - gamma P) V - R||_inf
    at most 1e-10 max(1, ||R||_inf), which bounds the error of V by that over (1 - gamma).
    """
    tolerance = 1e-10 * max(1.0, float(np.max(np.abs(rewards), initial=0.0)))

    def residual(values: np.ndarray) -> float:
        return float(np.max(np.abs(system @ values - rewards), initial=0.0))

    solution, _ = spla.bicgstab(system, rewards, rtol=1e-12, atol=0.0, maxiter=10_000)
    if residual(solution) <= tolerance:
        return np.asarray(solution)
    solution, _ = spla.gmres(
        system, rewards, x0=solution, rtol=1e-13, atol=0.0, restart=100, maxiter=100
    )
    error = residual(solution)
    if error > tolerance:
        raise RuntimeError(
            f"policy evaluation did not converge: residual {error:.3g} > {tolerance:.3g}"
        )
    return np.asarray(solution)


def policy_evaluation(mdp: TabularMDP, policy: Any, *, horizon: int | None = None) -> np.ndarray:
    """Return V^pi (S,) of a deterministic (S,) or stochastic (S, A) policy.

    With ``horizon=H``: equation 13.1's finite-horizon value, H backups from V^0 = 0,
    discounted by ``mdp.gamma`` (gamma = 1 sums the rewards). With ``None``: the
    infinite-horizon discounted value, by a linear solve (dense LU for S <= 3000, sparse LU
    up to 50,000 states, BiCGSTAB beyond).
    """
    checked = check_policy(mdp, policy)
    if horizon is None:
        return _evaluate(mdp, checked)  # with gamma = 1 it checks that pi terminates
    horizon = _check_positive_int(horizon, "horizon", minimum=0)
    transitions, rewards = policy_model(mdp, checked)
    values = np.zeros(mdp.num_states)
    for _ in range(horizon):
        values = rewards + mdp.gamma * np.asarray(transitions @ values).ravel()
    return values


def policy_iteration(
    mdp: TabularMDP, *, max_iterations: int = 1000, initial_policy: Any = None
) -> Solution:
    """Howard's policy iteration: evaluate pi exactly, improve greedily, until stable.

    An action changes only when it beats the current one by more than 1e-12 (relative), so
    ties never cycle. ``iterations`` counts evaluations.
    """
    max_iterations = _check_positive_int(max_iterations, "max_iterations")
    _refuse_divergent(mdp, "policy_iteration")
    policy = (
        np.zeros(mdp.num_states, dtype=np.intp)
        if initial_policy is None
        else check_policy(mdp, initial_policy)
    )
    if policy.ndim != 1:
        raise ValueError("initial_policy must be deterministic, shape (S,)")
    rows = np.arange(mdp.num_states)
    for iteration in range(1, max_iterations + 1):
        values = _evaluate(mdp, policy)
        q_values = q_from_values(mdp, values)
        best = np.argmax(q_values, axis=1)
        margin = 1e-12 * max(1.0, float(np.max(np.abs(values))))
        improves = q_values[rows, best] > q_values[rows, policy] + margin
        if not improves.any():
            return _frozen_solution(values, q_values, policy, iteration, True)
        policy = np.where(improves, best, policy)
    return _frozen_solution(values, q_values, policy, max_iterations, False)


def _frozen_solution(
    values: np.ndarray, q_values: np.ndarray, policy: np.ndarray, iterations: int, converged: bool
) -> Solution:
    for array in (values, q_values, policy):
        array.flags.writeable = False
    return Solution(values, q_values, policy, iterations, converged)


def backward_induction(mdp: TabularMDP, horizon: int) -> FiniteHorizonSolution:
    """Optimal H-step values and time-dependent policy: V_t = max_a Q_t, Q_t = R + gamma T V_(t+1).

    >>> from rlcore.envs import HallwayEnv
    >>> result = backward_induction(HallwayEnv().mdp.with_gamma(1.0), 4)
    >>> result.values[0, 0], result.policy[0, 0]  # four steps: reach the +1000
    (np.float64(1000.0), np.int64(1))
    """
    horizon = _check_positive_int(horizon, "horizon", minimum=0)
    operator = BellmanOperator(mdp)
    values = np.zeros((horizon + 1, mdp.num_states))
    q_values = np.zeros((horizon, mdp.num_states, mdp.num_actions))
    for time in range(horizon - 1, -1, -1):
        q_values[time] = operator.backup(values[time + 1], values[time])
    return FiniteHorizonSolution(values, q_values, np.argmax(q_values, axis=2))
