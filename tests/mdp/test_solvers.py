import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.envs import chain_mdp, grid_world_mdp, hallway_mdp, open_grid_layout, random_mdp
from rlcore.mdp import (
    TabularMDP,
    backward_induction,
    greedy_policy,
    policy_evaluation,
    policy_iteration,
    q_from_values,
    value_iteration,
)


def direct_solve(mdp, policy):
    """V^pi by a dense linear solve written out here, as an independent reference."""
    n = mdp.num_states
    transitions = mdp.transitions[np.arange(n), policy] * ~mdp.terminal[None, :]
    transitions[mdp.terminal] = 0.0
    rewards = mdp.rewards[np.arange(n), policy] * ~mdp.terminal
    return np.linalg.solve(np.eye(n) - mdp.gamma * transitions, rewards)


def test_hallway_q_star_is_1_and_729():
    solution = value_iteration(hallway_mdp(gamma=0.9))
    assert solution.converged
    assert solution.q_values[0, 0] == pytest.approx(1.0, abs=1e-8)
    assert solution.q_values[0, 1] == pytest.approx(729.0, abs=1e-8)
    assert solution.values[:4] == pytest.approx([729.0, 810.0, 900.0, 1000.0], abs=1e-8)
    assert solution.policy[:4].tolist() == [1, 1, 1, 1]
    assert solution.values[4] == 0.0  # the terminal state


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_chain_values_are_powers_of_gamma(gamma):
    mdp = chain_mdp(6, gamma=gamma)
    expected = [gamma ** (6 - 2 - s) for s in range(5)] + [0.0]
    for solution in (value_iteration(mdp, tol=1e-10), policy_iteration(mdp)):
        assert solution.values == pytest.approx(expected, abs=1e-10)
        assert solution.policy[:5].tolist() == [1] * 5


def test_finite_horizon_values_on_a_chain_for_each_horizon():
    # Chain 0-1-2-3 (3 terminal), reward 1 on entering 3. Always right from state 0: the
    # reward arrives at step 3, so V^H(0) = 0 for H < 3 and gamma^2 for H >= 3.
    mdp = chain_mdp(4, gamma=0.5)
    right = np.ones(4, dtype=int)
    for horizon, expected in enumerate([0.0, 0.0, 0.0, 0.25, 0.25, 0.25]):
        assert policy_evaluation(mdp, right, horizon=horizon)[0] == pytest.approx(expected)
    assert policy_evaluation(mdp, right, horizon=2)[1] == pytest.approx(0.5)
    result = backward_induction(mdp, 5)
    assert result.values[:, 0].tolist() == pytest.approx([0.25, 0.25, 0.25, 0.0, 0.0, 0.0])
    assert result.values.shape == (6, 4) and result.policy.shape == (5, 4)


def test_finite_horizon_gamma_one_is_the_plain_sum():
    mdp = hallway_mdp(step_reward=-1.0, gamma=1.0)
    right = np.array([1, 1, 1, 1, 0])
    assert policy_evaluation(mdp, right, horizon=4)[0] == pytest.approx(-1 - 1 - 1 + 1000)
    assert policy_evaluation(mdp, right, horizon=2)[0] == pytest.approx(-2.0)
    induction = backward_induction(mdp, 3)  # three steps cannot reach the goal: go left
    assert induction.values[0, 0] == pytest.approx(1.0) and induction.policy[0, 0] == 0


def test_stochastic_policy_evaluation_mixes_actions():
    mdp = hallway_mdp(length=1, gamma=0.9)  # one state: left pays 1, right pays 1000
    assert policy_evaluation(mdp, np.array([[0.25, 0.75], [0.5, 0.5]]))[0] == pytest.approx(750.25)


def test_frozen_lake_4x4_slippery_v_star():
    gym = pytest.importorskip("gymnasium")
    from rlcore.envs import mdp_from_gymnasium

    mdp = mdp_from_gymnasium(gym.make("FrozenLake-v1"), gamma=0.99)
    assert value_iteration(mdp).values[0] == pytest.approx(0.5420, abs=1e-3)
    assert policy_iteration(mdp).values[0] == pytest.approx(0.5420, abs=1e-3)


@settings(max_examples=25, deadline=None)
@given(
    num_states=st.integers(1, 12),
    num_actions=st.integers(1, 4),
    gamma=st.floats(0.0, 0.99),
    seed=st.integers(0, 2**16),
    stopping=st.sampled_from(["span", "sup"]),
)
def test_value_iteration_policy_iteration_and_linear_solve_agree(
    num_states, num_actions, gamma, seed, stopping
):
    mdp = random_mdp(num_states, num_actions, gamma=gamma, seed=seed)
    tol = 1e-6
    vi = value_iteration(mdp, tol=tol, stopping=stopping)
    pi = policy_iteration(mdp)
    assert vi.converged and pi.converged
    exact = direct_solve(mdp, pi.policy)
    assert np.max(np.abs(pi.values - exact)) < 1e-9
    assert np.max(np.abs(vi.values - exact)) <= tol  # values within tol of V*
    assert np.max(exact - direct_solve(mdp, vi.policy)) <= tol  # greedy policy tol-optimal
    assert np.max(np.abs(vi.q_values - q_from_values(mdp, exact))) <= tol


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), terminal_count=st.integers(1, 3))
def test_solvers_agree_with_terminal_states_and_sparse_storage(seed, terminal_count):
    dense = random_mdp(8, 3, gamma=0.9, seed=seed)
    terminal = np.zeros(8, dtype=bool)
    terminal[:terminal_count] = True
    dense = TabularMDP(dense.transitions, dense.rewards, 0.9, terminal=terminal)
    sparse = TabularMDP(
        sp.csr_matrix(dense.transition_matrix), dense.rewards, 0.9, terminal=terminal
    )
    expected = direct_solve(dense, policy_iteration(dense).policy)
    for mdp in (dense, sparse):
        assert np.max(np.abs(value_iteration(mdp, tol=1e-9).values - expected)) < 1e-9
        assert np.max(np.abs(policy_iteration(mdp).values - expected)) < 1e-9
        assert np.all(value_iteration(mdp).values[terminal] == 0.0)


def test_span_stopping_needs_fewer_sweeps_than_sup_norm_at_gamma_near_one():
    mdp = random_mdp(50, 4, gamma=0.99, seed=3)
    span, sup = value_iteration(mdp, tol=1e-6), value_iteration(mdp, tol=1e-6, stopping="sup")
    assert span.iterations * 10 < sup.iterations
    assert np.max(np.abs(span.values - sup.values)) < 1e-6


def test_float32_option_is_close_to_float64():
    mdp = random_mdp(200, 4, gamma=0.95, seed=1)
    single, double = (
        value_iteration(mdp, tol=1e-3, dtype=np.float32),
        value_iteration(mdp, tol=1e-3),
    )
    assert np.max(np.abs(single.values - double.values)) < 1e-3
    with pytest.raises(ValueError, match="dtype must be float64 or float32"):
        value_iteration(mdp, dtype=np.int32)


def test_warm_start_from_the_solution_stops_at_once():
    mdp = random_mdp(30, 3, gamma=0.95, seed=2)
    solution = value_iteration(mdp, tol=1e-9)
    assert value_iteration(mdp, tol=1e-6, initial_values=solution.values).iterations == 1


def test_not_converged_is_reported():
    solution = value_iteration(random_mdp(20, 2, gamma=0.999, seed=0), tol=1e-12, max_iterations=3)
    assert not solution.converged and solution.iterations == 3


def test_gamma_one_allowed_when_every_policy_terminates():
    # Every action moves right (or ends): all policies reach the terminal state.
    transitions = np.zeros((3, 2, 3))
    transitions[0, :, 1] = transitions[1, :, 2] = transitions[2, :, 2] = 1.0
    rewards = np.array([[1.0, 2.0], [5.0, 3.0], [0.0, 0.0]])
    mdp = TabularMDP(transitions, rewards, 1.0, terminal=np.array([False, False, True]))
    for solution in (value_iteration(mdp), policy_iteration(mdp)):
        assert solution.values.tolist() == pytest.approx([7.0, 5.0, 0.0])
        assert solution.converged


def test_gamma_one_refused_where_values_may_diverge():
    with pytest.raises(ValueError, match=r"needs gamma < 1.*from state 0"):
        value_iteration(hallway_mdp(gamma=1.0))
    with pytest.raises(ValueError, match="needs gamma < 1"):
        policy_iteration(random_mdp(4, 2, gamma=1.0))
    with pytest.raises(ValueError, match="never reaches a terminal state from state 0"):
        policy_evaluation(hallway_mdp(gamma=1.0), np.array([1, 0, 1, 1, 0]))


def test_large_sparse_grid_world_solves():
    mdp = grid_world_mdp(open_grid_layout(100, 100), slip=0.1, gamma=0.99)
    solution = value_iteration(mdp, tol=1e-4)
    assert solution.converged and mdp.is_sparse
    assert 0.0 < solution.values[0] < 1.0
    evaluated = policy_evaluation(mdp, solution.policy)
    assert abs(evaluated[0] - solution.values[0]) < 1e-4


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda m: value_iteration(m, tol=0), r"tol must be a positive number; got 0"),
        (lambda m: value_iteration(m, max_iterations=0), r"max_iterations must be an integer >= 1"),
        (lambda m: value_iteration(m, stopping="L2"), r"stopping must be 'span' or 'sup'"),
        (lambda m: value_iteration(m, initial_values=[0.0]), r"initial_values has shape \(1,\)"),
        (lambda m: policy_evaluation(m, [0, 1, 2, 0, 0]), r"policy\[2\] = 2 is not an action"),
        (lambda m: policy_evaluation(m, np.full((5, 2), 0.6)), r"policy\[0, :\] sums to 1.2"),
        (lambda m: policy_evaluation(m, [0, 1]), r"policy must be an int array of shape \(5,\)"),
        (lambda m: policy_evaluation(m, [0] * 5, horizon=-1), r"horizon must be an integer >= 0"),
        (lambda m: q_from_values(m, [np.nan] * 5), r"values\[0\] = nan is not finite"),
        (lambda m: greedy_policy(np.zeros(3)), r"q_values must have shape \(S, A\)"),
    ],
)
def test_bad_solver_arguments_name_the_value(call, message):
    with pytest.raises(ValueError, match=message):
        call(hallway_mdp())


def test_threaded_sparse_product_equals_the_single_threaded_one():
    from rlcore.mdp.bellman import BellmanOperator

    mdp = grid_world_mdp(open_grid_layout(60, 60), slip=0.2, gamma=0.95)
    values = np.random.default_rng(0).random(mdp.num_states) * ~mdp.terminal
    single = BellmanOperator(mdp, threads=1).q_values(values).copy()
    for threads in (2, 3):
        assert np.array_equal(BellmanOperator(mdp, threads=threads).q_values(values), single)
    expected = mdp.rewards + mdp.gamma * (mdp.transition_matrix @ values).reshape(-1, 4)
    assert np.allclose(single, expected, rtol=1e-14, atol=1e-14)
    threaded = value_iteration(mdp, tol=1e-8, threads=2)
    assert np.array_equal(threaded.values, value_iteration(mdp, tol=1e-8, threads=1).values)
    with pytest.raises(ValueError, match="threads must be a positive integer; got 0"):
        BellmanOperator(mdp, threads=0)


def test_policy_evaluation_of_a_very_large_sparse_mdp_is_iterative_and_exact():
    mdp = grid_world_mdp(open_grid_layout(260, 260), slip=0.1, gamma=0.95)  # 67,600 states
    solution = value_iteration(mdp, tol=1e-9)
    evaluated = policy_evaluation(mdp, solution.policy)  # past the sparse-LU size: Krylov
    assert np.max(np.abs(evaluated - solution.values)) < 1e-8
