import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.mdp import TabularMDP


def two_state(**overrides):
    arguments = dict(
        transitions=np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]]),
        rewards=np.array([[1.0, 0.0], [0.0, 2.0]]),
        gamma=0.9,
    )
    arguments.update(overrides)
    return TabularMDP(arguments.pop("transitions"), arguments.pop("rewards"), **arguments)


def test_properties_and_read_only_arrays():
    mdp = two_state(terminal=np.array([False, True]), state_names=["a", "b"])
    assert (mdp.num_states, mdp.num_actions, mdp.gamma) == (2, 2, 0.9)
    assert mdp.initial.tolist() == [1.0, 0.0]
    assert mdp.state_names == ("a", "b")
    assert mdp.transition_matrix.shape == (4, 2)
    assert mdp.transition_matrix[1].tolist() == [1.0, 0.0]  # row s * A + a = (0, 1)
    with pytest.raises(ValueError):
        mdp.transitions[0, 0, 0] = 3.0


def test_rewards_of_shape_s_a_s_are_reduced_to_their_expectation():
    transitions = np.array([[[0.25, 0.75]], [[0.0, 1.0]]])
    rewards = np.array([[[4.0, 8.0]], [[0.0, 1.0]]])
    mdp = TabularMDP(transitions, rewards, gamma=0.5)
    assert mdp.rewards[:, 0].tolist() == [0.25 * 4 + 0.75 * 8, 1.0]
    assert mdp.transition_rewards is not None and mdp.transition_rewards[0, 0, 1] == 8.0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"transitions": np.array([[[0.5, 0.4], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])},
            r"transitions\[0, 0, :\] sums to 0.9",
        ),
        (
            {"transitions": np.array([[[1.2, -0.2], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])},
            r"transitions\[0, 0, 1\] = -0.2",
        ),
        (
            {"transitions": np.array([[[np.nan, 1.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])},
            r"transitions\[0, 0, 0\] = nan",
        ),
        (
            {"transitions": np.array([[[np.inf, 1.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])},
            r"transitions\[0, 0, :\] sums to",
        ),
        ({"transitions": np.ones((2, 2, 3)) / 3}, r"shape \(S, A, S\).*\(2, 2, 3\)"),
        ({"rewards": np.array([[np.nan, 0.0], [0.0, 1.0]])}, r"rewards\[0, 0\] = nan"),
        ({"rewards": np.array([[0.0, 0.0], [np.inf, 1.0]])}, r"rewards\[1, 0\] = inf"),
        ({"rewards": np.zeros((3, 2))}, r"rewards has shape \(3, 2\); expected \(2, 2\)"),
        ({"gamma": 1.5}, r"gamma must be in \[0, 1\]; got 1.5"),
        ({"gamma": -0.1}, r"gamma must be in \[0, 1\]; got -0.1"),
        ({"gamma": "0.9"}, r"gamma must be a number"),
        ({"terminal": np.array([0, 1])}, r"terminal must be a bool mask"),
        ({"terminal": np.array([True])}, r"terminal has shape \(1,\)"),
        ({"initial": 2}, r"initial state 2 is outside 0..1"),
        ({"initial": [0.5, 0.6]}, r"initial sums to 1.1"),
        ({"initial": [-0.5, 1.5]}, r"initial\[0\] = -0.5"),
        ({"state_names": ["only one"]}, r"state_names must be 2 strings"),
        ({"transitions": np.array([[[True, False]], [[False, True]]])}, r"numeric array"),
    ],
)
def test_invalid_input_names_the_problem(overrides, message):
    with pytest.raises(ValueError, match=message):
        two_state(**overrides)


def test_sparse_per_action_matrices_match_dense():
    dense = two_state()
    per_action = [sp.csr_matrix(dense.transitions[:, a, :]) for a in range(2)]
    sparse = TabularMDP(per_action, dense.rewards, gamma=0.9)
    assert sparse.is_sparse
    assert np.array_equal(sparse.transition_matrix.toarray(), dense.transition_matrix)
    assert np.array_equal(sparse.transitions, dense.transitions)
    stacked = TabularMDP(sp.csr_matrix(dense.transition_matrix), dense.rewards, gamma=0.9)
    assert np.array_equal(stacked.transition_matrix.toarray(), dense.transition_matrix)


def test_sparse_validation_names_state_and_action():
    bad = [sp.eye(3, format="csr"), sp.csr_matrix(np.diag([1.0, 0.5, 1.0]))]
    with pytest.raises(ValueError, match=r"transitions\[1, 1, :\] sums to 0.5"):
        TabularMDP(bad, np.zeros((3, 2)), gamma=0.9)
    negative = [
        sp.eye(3, format="csr"),
        sp.csr_matrix(np.array([[1.0, 0, 0], [0, 1, 0], [0, 1.5, -0.5]])),
    ]
    with pytest.raises(ValueError, match=r"transitions\[2, 1, 2\] = -0.5"):
        TabularMDP(negative, np.zeros((3, 2)), gamma=0.9)
    with pytest.raises(ValueError, match=r"shape \(S \* A, S\)"):
        TabularMDP(sp.eye(3, format="csr"), np.zeros((3, 2)), gamma=0.9)
    with pytest.raises(ValueError, match="need dense transitions"):
        TabularMDP([sp.eye(2), sp.eye(2)], np.zeros((2, 2, 2)), gamma=0.9)


def test_with_gamma_shares_arrays():
    mdp = two_state()
    other = mdp.with_gamma(0.5)
    assert other.gamma == 0.5 and mdp.gamma == 0.9
    assert other.transitions is mdp.transitions
    with pytest.raises(ValueError, match="gamma must be in"):
        mdp.with_gamma(2.0)


@settings(max_examples=40, deadline=None)
@given(
    num_states=st.integers(1, 6),
    num_actions=st.integers(1, 3),
    seed=st.integers(0, 10_000),
    error=st.floats(1e-6, 0.5),
)
def test_property_rows_off_by_more_than_tolerance_are_refused(num_states, num_actions, seed, error):
    rng = np.random.default_rng(seed)
    transitions = rng.random((num_states, num_actions, num_states))
    transitions /= transitions.sum(axis=2, keepdims=True)
    rewards = rng.normal(size=(num_states, num_actions))
    TabularMDP(transitions, rewards, gamma=0.9)  # valid
    s, a = rng.integers(num_states), rng.integers(num_actions)
    transitions[s, a] *= 1.0 + error
    with pytest.raises(ValueError, match=rf"transitions\[{s}, {a}, :\] sums to"):
        TabularMDP(transitions, rewards, gamma=0.9)


@settings(max_examples=30, deadline=None)
@given(gamma=st.one_of(st.floats(allow_nan=True), st.integers(-5, 5)))
def test_property_gamma_outside_unit_interval_is_refused(gamma):
    mdp_arguments = dict(transitions=np.ones((1, 1, 1)), rewards=np.zeros((1, 1)))
    if (isinstance(gamma, float) and 0.0 <= gamma <= 1.0) or gamma in (0, 1):
        TabularMDP(**mdp_arguments, gamma=gamma)
    else:
        with pytest.raises(ValueError, match="gamma"):
            TabularMDP(**mdp_arguments, gamma=gamma)
