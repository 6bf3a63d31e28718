"""Gauss-Seidel sweeps and ``sweeps="auto"`` against synchronous sweeps and policy iteration.

Every solve is held to the guarantee of ``value_iteration``: values within ``tol`` of V*
(V* from policy iteration's exact linear solves), a ``tol``-optimal greedy policy, and a
synchronous Bellman residual of the returned values, computed here with SciPy alone, whose
MacQueen bounds are tight and contain V*.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from rlcore.envs import grid_world_mdp, open_grid_layout, random_mdp
from rlcore.mdp import (
    TabularMDP,
    policy_evaluation,
    policy_iteration,
    solvers,
    sweeps,
    value_iteration,
)
from rlcore.mdp.csr import gauss_seidel_sweep

METHODS = ("synchronous", "gauss-seidel", "auto")


def bellman(mdp, values):
    """B V = max_a [R + gamma T V], 0 on terminal states, by SciPy's product alone."""
    values = np.where(mdp.terminal, 0.0, values)
    backed = mdp.rewards + mdp.gamma * (mdp.transition_matrix @ values).reshape(
        mdp.num_states, mdp.num_actions
    )
    return np.where(mdp.terminal, 0.0, backed.max(axis=1))


@pytest.fixture(autouse=True)
def shifts(monkeypatch):
    """The shifts value_iteration adds to B V on return, as the stopping test gives them."""
    recorded = []
    shift = sweeps.StoppingTest.shift

    def recording(self, low, high):
        recorded.append(shift(self, low, high))
        return recorded[-1]

    monkeypatch.setattr(sweeps.StoppingTest, "shift", recording)
    return recorded


def assert_guarantee(mdp, solution, tol, v_star, shifts):
    """Values within tol of V*, greedy policy tol-optimal, the residual test holds."""
    assert solution.converged
    assert np.max(np.abs(solution.values - v_star)) <= tol
    assert np.max(v_star - policy_evaluation(mdp, solution.policy)) <= tol
    assert np.all(solution.values[mdp.terminal] == 0.0)
    # The values returned are U + shift off the terminal states, where U = B V is the
    # backup of the iterate V that passed the test g span(B V - V) < tol. B contracts
    # spans by gamma, so U's own synchronous residual d = B U - U, computed here, has
    # g span(d) < gamma tol, and MacQueen's bounds [B U + g min d, B U + g max d] hold V*.
    backed_up = np.where(mdp.terminal, 0.0, solution.values - shifts[-1])
    residual = bellman(mdp, backed_up) - backed_up
    factor = mdp.gamma / (1.0 - mdp.gamma)
    assert factor * (residual.max() - residual.min()) < mdp.gamma * tol * (1 + 1e-9)
    slack = 1e-9 * max(1.0, float(np.max(np.abs(v_star))))
    assert np.all(bellman(mdp, backed_up) + factor * residual.min() <= v_star + slack)
    assert np.all(v_star <= bellman(mdp, backed_up) + factor * residual.max() + slack)


def sparse_random(num_states, num_actions, *, gamma, seed, terminal_count=0, branching=4):
    """A random sparse MDP (k successors a row, so self-loops too), with terminal states."""
    base = random_mdp(num_states, num_actions, gamma=gamma, branching=branching, seed=seed)
    terminal = np.zeros(num_states, dtype=bool)
    terminal[np.random.default_rng(seed).choice(num_states, terminal_count, replace=False)] = True
    return TabularMDP(base.transition_matrix, base.rewards, gamma, terminal=terminal)


def two_state_chain():
    """State 0: move to 1 (reward 1) or stay (reward 0); state 1: reward 2, stays w.p. 0.5.

    V*(1) = 2 + 0.9 (0.5 V*(1) + 0.5 V*(0)) and V*(0) = 1 + 0.9 V*(1), so
    V*(1) (1 - 0.45 - 0.405) = 2 + 0.45: V*(1) = 2.45 / 0.145 = 490/29 and
    V*(0) = 1 + 0.9 * 490/29 = 470/29.
    """
    transitions = np.zeros((2, 2, 2))
    transitions[0, 0, 1] = transitions[0, 1, 0] = 1.0
    transitions[1, :, :] = 0.5
    rewards = np.array([[1.0, 0.0], [2.0, 2.0]])
    return TabularMDP(sp.csr_matrix(transitions.reshape(4, 2)), rewards, 0.9)


def test_one_gauss_seidel_sweep_by_hand():
    mdp = two_state_chain()
    matrix = sp.csr_matrix(mdp.gamma * mdp.transition_matrix)
    old, new = np.zeros(2), np.zeros(2)
    bounds = gauss_seidel_sweep(matrix, mdp.rewards.ravel(), mdp.terminal, old, new)
    # B(0) = (max(1, 0), 2): the synchronous residual of V = 0 lies in [1, 2].
    assert bounds == (1.0, 2.0)
    # State 0 first: max(1 + 0.9 * 0, 0 / (1 - 0.9)) = 1. State 1 reads it and solves for
    # its self-loop: (2 + 0.9 * 0.5 * 1) / (1 - 0.9 * 0.5) = 2.45 / 0.55 = 49/11.
    assert new[0] == 1.0
    assert new[1] == pytest.approx(49 / 11, rel=1e-15)
    reverse = np.zeros(2)
    gauss_seidel_sweep(matrix, mdp.rewards.ravel(), mdp.terminal, old, reverse, reverse=True)
    # State 1 first, from V(0) = 0: 2 / 0.55 = 40/11; then state 0: 1 + 0.9 * 40/11 = 47/11.
    assert reverse[1] == pytest.approx(40 / 11, rel=1e-15)
    assert reverse[0] == pytest.approx(47 / 11, rel=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_two_state_chain_values_by_hand(method):
    solution = value_iteration(two_state_chain(), tol=1e-10, sweeps=method)
    assert solution.converged
    assert solution.values == pytest.approx([470 / 29, 490 / 29], abs=1e-10)
    assert solution.policy.tolist() == [0, 0]


def test_v_star_is_a_fixed_point_of_a_gauss_seidel_sweep():
    mdp = sparse_random(300, 3, gamma=0.9, seed=1, terminal_count=5)
    v_star = policy_iteration(mdp).values
    matrix = sp.csr_matrix(mdp.gamma * mdp.transition_matrix)
    for reverse in (False, True):
        new = np.empty_like(v_star)
        low, high = gauss_seidel_sweep(
            matrix, mdp.rewards.ravel(), mdp.terminal, v_star, new, reverse=reverse
        )
        assert max(high, -low) < 1e-12
        assert np.max(np.abs(new - v_star)) < 1e-12


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("seed", "terminal_count", "gamma"), [(0, 0, 0.9), (1, 3, 0.95), (2, 20, 0.99)]
)
def test_random_sparse_mdps_agree_with_policy_iteration(
    method, seed, terminal_count, gamma, shifts
):
    mdp = sparse_random(2000, 4, gamma=gamma, seed=seed, terminal_count=terminal_count)
    v_star = policy_iteration(mdp).values
    for tol in (1e-2, 1e-8):
        solution = value_iteration(mdp, tol=tol, sweeps=method)
        assert_guarantee(mdp, solution, tol, v_star, shifts)


@pytest.mark.parametrize("stopping", ["span", "sup"])
def test_grid_world_of_a_few_thousand_states_every_method_agrees(stopping, shifts):
    mdp = grid_world_mdp(open_grid_layout(60, 60), slip=0.1, gamma=0.99)  # 3,600 states
    v_star = policy_iteration(mdp).values
    tol = 1e-3
    solutions = {}
    for method in METHODS:
        solutions[method] = value_iteration(mdp, tol=tol, stopping=stopping, sweeps=method)
        assert_guarantee(mdp, solutions[method], tol, v_star, shifts)
    # Value flows from the goal along the whole grid: in-place sweeps need far fewer.
    assert solutions["gauss-seidel"].iterations * 3 < solutions["synchronous"].iterations


def test_auto_probes_then_chooses_gauss_seidel_on_a_large_grid(monkeypatch, shifts):
    monkeypatch.setattr(solvers, "GAUSS_SEIDEL_STATES", 3000)  # "large" from 3,000 states
    mdp = grid_world_mdp(open_grid_layout(60, 60), slip=0.1, gamma=0.99)
    v_star = policy_iteration(mdp).values
    tol = 1e-2
    auto = value_iteration(mdp, tol=tol)
    assert_guarantee(mdp, auto, tol, v_star, shifts)
    gauss_seidel = value_iteration(mdp, tol=tol, sweeps="gauss-seidel")
    assert_guarantee(mdp, gauss_seidel, tol, v_star, shifts)
    # The probe runs PROBE_SWEEPS synchronous sweeps, then goes on with Gauss-Seidel's.
    assert auto.iterations == sweeps.PROBE_SWEEPS + gauss_seidel.iterations
    # Below GAUSS_SEIDEL_STATES "auto" is plain synchronous sweeps, without a probe.
    monkeypatch.setattr(solvers, "GAUSS_SEIDEL_STATES", 100_000)
    synchronous = value_iteration(mdp, tol=tol, sweeps="synchronous")
    assert value_iteration(mdp, tol=tol).iterations == synchronous.iterations


def test_auto_keeps_synchronous_sweeps_on_a_well_mixing_model(monkeypatch, shifts):
    # Every state reaches many others at once: the span of synchronous iterates shrinks
    # much faster than Gauss-Seidel's error, and the probe sees it.
    monkeypatch.setattr(solvers, "GAUSS_SEIDEL_STATES", 100)
    mdp = sparse_random(1000, 2, gamma=0.99, seed=4, branching=30)
    tol = 1e-6
    auto = value_iteration(mdp, tol=tol)
    synchronous = value_iteration(mdp, tol=tol, sweeps="synchronous")
    assert auto.iterations == synchronous.iterations + sweeps.PROBE_SWEEPS
    assert_guarantee(mdp, auto, tol, policy_iteration(mdp).values, shifts)


@pytest.mark.parametrize("method", ["gauss-seidel", "synchronous"])
def test_gamma_close_to_one(method, shifts):
    mdp = sparse_random(1000, 3, gamma=0.999, seed=5, terminal_count=2)
    v_star = policy_iteration(mdp).values
    assert_guarantee(mdp, value_iteration(mdp, tol=1e-4, sweeps=method), 1e-4, v_star, shifts)


def test_gamma_one_with_terminal_states_is_confirmed_exactly():
    # A chain that always ends: reward 1 a step, 3 steps from state 0 to the terminal state.
    transitions = np.zeros((4, 1, 4))
    for state in range(3):
        transitions[state, 0, state + 1] = 1.0
    transitions[3, 0, 3] = 1.0
    terminal = np.array([False, False, False, True])
    mdp = TabularMDP(
        sp.csr_matrix(transitions.reshape(4, 4)), np.ones((4, 1)), 1.0, terminal=terminal
    )
    solution = value_iteration(mdp, sweeps="gauss-seidel")
    assert solution.converged
    assert solution.values.tolist() == [3.0, 2.0, 1.0, 0.0]


def test_a_single_state():
    # One state, one action, reward 1, staying forever: V* = 1 / (1 - 0.9) = 10.
    mdp = TabularMDP(sp.csr_matrix(np.ones((1, 1))), np.ones((1, 1)), 0.9)
    for method in METHODS:
        solution = value_iteration(mdp, tol=1e-9, sweeps=method)
        assert solution.converged and solution.values[0] == pytest.approx(10.0, abs=1e-9)
        # One sweep: d = B(0) - 0 = 1 has span 0, and MacQueen's midpoint is exact:
        # B(0) + 0.9 / (1 - 0.9) * 1 = 1 + 9 = 10.
        assert solution.iterations == 1


def test_terminal_states_stay_at_zero_and_are_never_bootstrapped(shifts):
    mdp = sparse_random(500, 2, gamma=0.95, seed=6, terminal_count=100)
    solution = value_iteration(mdp, tol=1e-8, sweeps="gauss-seidel")
    assert np.all(solution.values[mdp.terminal] == 0.0)
    assert np.all(solution.q_values[mdp.terminal] == 0.0)
    assert_guarantee(mdp, solution, 1e-8, policy_iteration(mdp).values, shifts)


@pytest.mark.parametrize("method", ["gauss-seidel", "auto"])
def test_initial_values_warm_start(method, shifts):
    mdp = sparse_random(400, 3, gamma=0.95, seed=7, terminal_count=4)
    v_star = policy_iteration(mdp).values
    warm = value_iteration(mdp, tol=1e-8, sweeps=method, initial_values=v_star)
    assert warm.iterations == 1
    assert_guarantee(mdp, warm, 1e-8, v_star, shifts)
    # Nonzero initial values on terminal states are ignored (they are worth 0).
    shifted = np.where(mdp.terminal, 123.0, v_star)
    assert value_iteration(mdp, tol=1e-8, sweeps=method, initial_values=shifted).iterations == 1


@pytest.mark.parametrize("method", METHODS)
def test_too_few_iterations_is_reported_as_not_converged(method):
    mdp = grid_world_mdp(open_grid_layout(30, 30), slip=0.1, gamma=0.99)
    solution = value_iteration(mdp, tol=1e-8, sweeps=method, max_iterations=3)
    assert not solution.converged
    assert solution.iterations == 3


def test_auto_with_fewer_iterations_than_its_probe(monkeypatch):
    monkeypatch.setattr(solvers, "GAUSS_SEIDEL_STATES", 100)
    mdp = grid_world_mdp(open_grid_layout(30, 30), slip=0.1, gamma=0.99)
    for limit in (1, 2, sweeps.PROBE_SWEEPS, sweeps.PROBE_SWEEPS + 2):
        solution = value_iteration(mdp, tol=1e-8, max_iterations=limit)
        assert not solution.converged and solution.iterations == limit


def test_float32_gauss_seidel_is_close_to_float64():
    mdp = grid_world_mdp(open_grid_layout(40, 40), slip=0.1, gamma=0.95)
    double = value_iteration(mdp, tol=1e-4, sweeps="gauss-seidel")
    single = value_iteration(mdp, tol=1e-4, sweeps="gauss-seidel", dtype=np.float32)
    assert single.converged and np.max(np.abs(single.values - double.values)) < 1e-4


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        ("jacobi", r"sweeps must be 'auto', 'synchronous' or 'gauss-seidel'; got 'jacobi'"),
        (None, r"sweeps must be 'auto', 'synchronous' or 'gauss-seidel'; got None"),
    ],
)
def test_bad_sweeps_value_is_refused(sweep, message):
    with pytest.raises(ValueError, match=message):
        value_iteration(two_state_chain(), sweeps=sweep)


def test_gauss_seidel_on_a_dense_mdp_is_refused_with_a_clear_message():
    dense = random_mdp(10, 2, seed=0)
    with pytest.raises(ValueError, match=r"sweeps='gauss-seidel' needs a sparse MDP"):
        value_iteration(dense, sweeps="gauss-seidel")
    assert value_iteration(dense, sweeps="auto").converged  # "auto" is synchronous there


@pytest.mark.parametrize("method", ["gauss-seidel", "synchronous"])
def test_progress_bar_on_stderr(method, monkeypatch, capsys):
    monkeypatch.setattr(sweeps, "PROGRESS_DELAY", 0.0)
    mdp = grid_world_mdp(open_grid_layout(30, 30), slip=0.1, gamma=0.99)
    with_bar = value_iteration(mdp, tol=1e-6, sweeps=method, progress=True)
    captured = capsys.readouterr()
    assert "value iteration" in captured.err and "sweep" in captured.err
    assert captured.out == ""
    without = value_iteration(mdp, tol=1e-6, sweeps=method)
    assert np.array_equal(with_bar.values, without.values)
    assert capsys.readouterr().err == ""
