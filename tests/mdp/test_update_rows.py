"""TabularMDP.update_rows: rows replaced in place equal an MDP built with them."""

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.envs import random_mdp
from rlcore.mdp import TabularMDP, value_iteration


def assert_same(first: TabularMDP, second: TabularMDP) -> None:
    np.testing.assert_array_equal(first.rewards, second.rewards)
    np.testing.assert_array_equal(first.terminal, second.terminal)
    if first.is_sparse:
        for name in ("indptr", "indices", "data"):
            a, b = (getattr(mdp.transition_matrix, name) for mdp in (first, second))
            np.testing.assert_array_equal(a, b, err_msg=name)
    else:
        np.testing.assert_array_equal(first.transitions, second.transitions)


def random_rows(count: int, num_states: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` random distributions over the states, with 1 to 4 nonzeros each."""
    rows = np.zeros((count, num_states))
    for row in rows:
        support = rng.choice(num_states, size=int(rng.integers(1, 5)), replace=False)
        row[support] = rng.random(support.size) + 0.1
        row /= row.sum()
    return rows


def rebuilt(mdp: TabularMDP, pairs: np.ndarray, rows: np.ndarray, rewards: np.ndarray,
            terminal: np.ndarray | None = None) -> TabularMDP:
    """The MDP built from scratch with the rows replaced."""
    matrix = mdp.transition_matrix
    dense = np.asarray(matrix.toarray() if sp.issparse(matrix) else matrix).copy()
    dense[pairs] = rows
    table = mdp.rewards.copy().reshape(-1)
    table[pairs] = rewards
    transitions = sp.csr_matrix(dense) if mdp.is_sparse else dense.reshape(
        mdp.num_states, mdp.num_actions, mdp.num_states)
    return TabularMDP(transitions, table.reshape(mdp.rewards.shape), mdp.gamma,
                      terminal=mdp.terminal if terminal is None else terminal)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_replaced_rows_equal_a_rebuild(seed: int, sparse: bool, sparse_block: bool) -> None:
    rng = np.random.default_rng(seed)
    mdp = random_mdp(9, 3, gamma=0.9, branching=3 if sparse else None, seed=seed % 100)
    for _ in range(4):  # several updates of the same MDP, some changing a row's nonzeros
        count = int(rng.integers(0, 6))
        pairs = np.sort(rng.choice(27, size=count, replace=False))
        rows, rewards = random_rows(count, 9, rng), rng.normal(size=count)
        terminal = rng.random(9) < 0.2 if rng.random() < 0.5 else None
        expected = rebuilt(mdp, pairs, rows, rewards, terminal)
        mdp.update_rows(pairs, sp.csr_matrix(rows) if sparse_block else rows, rewards,
                        terminal=terminal)
        assert mdp.is_sparse == sparse
        assert_same(mdp, expected)
    assert value_iteration(mdp).values.tolist() == value_iteration(expected).values.tolist()


def test_the_arrays_it_was_built_on_and_clones_are_never_written() -> None:
    transitions = np.array([[[1.0, 0.0]], [[0.0, 1.0]]])
    mdp = TabularMDP(transitions, [[0.0], [1.0]], gamma=0.9)  # a view of ``transitions``
    clone = mdp.with_gamma(0.5)
    mdp.update_rows([1], [[0.5, 0.5]], [3.0])
    assert transitions[1, 0].tolist() == [0.0, 1.0]
    assert clone.transitions[1, 0].tolist() == [0.0, 1.0] and clone.rewards[1, 0] == 1.0
    assert mdp.transitions[1, 0].tolist() == [0.5, 0.5] and mdp.rewards[1, 0] == 3.0
    assert not mdp.transitions.flags.writeable and not mdp.rewards.flags.writeable
    mdp.update_rows([0], [[0.25, 0.75]], [2.0])  # now its own arrays: written in place
    assert mdp.transitions[:, 0].tolist() == [[0.25, 0.75], [0.5, 0.5]]
    clone.update_rows([0], [[0.0, 1.0]], [0.0])
    assert mdp.transitions[0, 0].tolist() == [0.25, 0.75]


def test_a_sparse_clone_is_not_written() -> None:
    mdp = random_mdp(5, 2, branching=2, seed=0)
    before = mdp.transition_matrix.toarray()
    clone = mdp.with_gamma(0.5)
    same_length = np.zeros((1, 5))
    same_length[0, [0, 4]] = 0.5
    mdp.update_rows([3], same_length, [0.0])
    np.testing.assert_array_equal(clone.transition_matrix.toarray(), before)


@pytest.mark.parametrize(
    ("pairs", "transitions", "rewards", "message"),
    [
        ([5], [[0.5, 0.5]], [0.0], r"must be increasing rows s \* A \+ a in 0\.\.3; got \[5\]"),
        ([-1], [[0.5, 0.5]], [0.0], r"in 0\.\.3; got \[-1\]"),
        ([1, 1], [[0.5, 0.5], [0.5, 0.5]], [0.0, 0.0], r"increasing .*; got \[1, 1\]"),
        ([2, 1], [[0.5, 0.5], [0.5, 0.5]], [0.0, 0.0], r"increasing .*; got \[2, 1\]"),
        ([0.5], [[0.5, 0.5]], [0.0], r"pairs must be increasing rows .*; got \[0\.5\]"),
        ([2], [[0.5, 0.4]], [0.0], r"transitions\[1, 0, :\] sums to 0\.9"),
        ([3], [[-0.5, 1.5]], [0.0], r"transitions\[1, 1, 0\] = -0\.5 is not a probability"),
        ([1], [[0.5, 0.5, 0.0]], [0.0], r"transitions has shape \(1, 3\); expected \(1, 2\)"),
        ([1], [[0.5, 0.5]], [np.nan], r"rewards must be finite, of shape \(1,\)"),
    ],
)
@pytest.mark.parametrize("sparse", [False, True])
def test_bad_rows_are_refused_and_leave_the_mdp_unchanged(
    pairs: list, transitions: list, rewards: list, message: str, sparse: bool
) -> None:
    dense = np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])
    given_transitions = sp.csr_matrix(dense.reshape(4, 2)) if sparse else dense
    mdp = TabularMDP(given_transitions, np.zeros((2, 2)), gamma=0.9)
    with pytest.raises(ValueError, match=message):
        mdp.update_rows(pairs, transitions, rewards)
    np.testing.assert_array_equal(mdp.transitions, dense)
    np.testing.assert_array_equal(mdp.rewards, np.zeros((2, 2)))


def test_a_bad_terminal_mask_and_transition_rewards_are_refused() -> None:
    mdp = TabularMDP([[[1.0, 0.0]], [[0.0, 1.0]]], [[0.0], [1.0]], gamma=0.9)
    with pytest.raises(ValueError, match="terminal has shape"):
        mdp.update_rows([0], [[1.0, 0.0]], [0.0], terminal=np.zeros(3, dtype=bool))
    with_rewards = TabularMDP([[[1.0, 0.0]], [[0.0, 1.0]]], np.ones((2, 1, 2)), gamma=0.9)
    with pytest.raises(ValueError, match=r"not R\(s, a, s'\)"):
        with_rewards.update_rows([0], [[1.0, 0.0]], [0.0])
