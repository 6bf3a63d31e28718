import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.envs import hallway_mdp, random_mdp
from rlcore.mdp import TabularMDP, value_iteration
from rlcore.model_based import TransitionCounts, laplace_estimate


def _counts_with_rate(samples: int, num_outcomes: int = 5) -> np.ndarray:
    """#(s0, a, .) for ``samples`` draws of which 40 percent gave outcome 0."""
    counts = np.zeros((num_outcomes, 1, num_outcomes))
    hits = round(0.4 * samples)
    counts[0, 0, 0] = hits
    counts[0, 0, 1] = samples - hits
    return counts


@pytest.mark.parametrize(("samples", "expected"), [(5, 0.3), (50, 0.381), (500, 0.398)])
def test_laplace_worked_example(samples: int, expected: float) -> None:
    # The chapter: 5 outcomes, the event seen 40 percent of the time.
    estimate = laplace_estimate(_counts_with_rate(samples))
    # The chapter truncates to three digits: 21 / 55 = 0.3818... is printed as 0.381.
    assert math.floor(float(estimate[0, 0, 0]) * 1000) / 1000 == expected
    hits = 0.4 * samples
    assert estimate[0, 0, 0] == pytest.approx((hits + 1) / (samples + 5))


def test_laplace_no_data_is_uniform() -> None:
    estimate = laplace_estimate(np.zeros((4, 3, 4)))
    np.testing.assert_array_equal(estimate, np.full((4, 3, 4), 0.25))
    assert np.all(laplace_estimate(np.zeros((4, 3, 4)), smoothing=0.0) == 0.25)


def test_laplace_general_smoothing() -> None:
    counts = np.zeros((3, 1, 3))
    counts[0, 0] = [4, 1, 0]
    np.testing.assert_allclose(
        laplace_estimate(counts, smoothing=0.5)[0, 0], [4.5 / 6.5, 1.5 / 6.5, 0.5 / 6.5]
    )
    np.testing.assert_allclose(laplace_estimate(counts, smoothing=0.0)[0, 0], [0.8, 0.2, 0.0])


@pytest.mark.parametrize(
    ("counts", "smoothing", "message"),
    [
        (np.zeros((2, 1, 3)), 1.0, "shape"),
        (-np.ones((2, 1, 2)), 1.0, r"counts\[0, 0, 0\] = -1.0"),
        (np.zeros((2, 1, 2)), -1.0, "smoothing must be .* got -1.0"),
        (np.zeros((2, 1, 2)), float("nan"), "smoothing"),
    ],
)
def test_laplace_bad_input(counts: np.ndarray, smoothing: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        laplace_estimate(counts, smoothing=smoothing)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(1, 5),
    st.integers(1, 3),
    st.lists(st.integers(0, 9), min_size=1, max_size=125),
    st.floats(0.0, 3.0),
)
def test_laplace_rows_are_distributions(
    num_states: int, num_actions: int, values: list[int], smoothing: float
) -> None:
    size = num_states * num_actions * num_states
    shape = (num_states, num_actions, num_states)
    counts = np.resize(np.array(values, dtype=float), size).reshape(shape)
    estimate = laplace_estimate(counts, smoothing=smoothing)
    assert np.all(estimate >= 0)
    np.testing.assert_allclose(estimate.sum(axis=2), 1.0)


def test_observe_counts_and_visits() -> None:
    counts = TransitionCounts(3, 2)
    counts.observe(0, 1, 1.0, 2)
    counts.observe(0, 1, 1.0, 2)
    counts.observe(0, 1, 1.0, 0)
    counts.observe(2, 0, 0.0, 1, terminated=True)
    assert counts.counts[0, 1].tolist() == [1, 0, 2]
    assert counts.visits.tolist() == [[0, 3], [0, 0], [1, 0]]
    assert counts.terminal.tolist() == [False, True, False]
    assert sorted(counts.predecessors(2)) == [(0, 1)]
    next_states, numbers = counts.successors(0, 1)
    assert dict(zip(next_states.tolist(), numbers.tolist(), strict=True)) == {2: 2, 0: 1}
    np.testing.assert_array_equal(counts.count_matrix().toarray().reshape(3, 2, 3), counts.counts)


def test_reward_estimate_deterministic_is_exact() -> None:
    counts = TransitionCounts(2, 2)
    for _ in range(7):
        counts.observe(0, 1, 0.1, 1)
    estimate = counts.reward_estimate()
    assert estimate[0, 1] == 0.1  # exactly the observed reward, not a rounded mean
    assert estimate[0, 0] == 0.0 and estimate[1, 1] == 0.0  # the default for unvisited pairs
    assert counts.reward_estimate(default=5.0)[1, 0] == 5.0


def test_reward_estimate_noisy_is_the_mean() -> None:
    rng = np.random.default_rng(3)
    rewards = rng.normal(2.0, 1.0, size=2000)
    counts = TransitionCounts(2, 1)
    for reward in rewards:
        counts.observe(1, 0, float(reward), 0)
    assert counts.reward_estimate()[1, 0] == pytest.approx(float(np.mean(rewards)), abs=1e-12)
    assert counts.reward_estimate()[1, 0] == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((3, 0, 1.0, 0), r"state 3 is outside the observation space Discrete\(3\)"),
        ((0, 2, 1.0, 0), r"action 2 is outside the action space Discrete\(2\)"),
        ((0, 0, 1.0, -1), r"next_state -1 is outside"),
        ((0, 0, float("nan"), 0), "reward must be a finite number; got nan"),
        ((0.5, 0, 1.0, 0), "state 0.5 is not an integer state"),
    ],
)
def test_observe_bad_input(arguments: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TransitionCounts(3, 2).observe(*arguments)


@pytest.mark.parametrize("dense", [True, False])
def test_to_mdp_round_trip(dense: bool) -> None:
    # Counts proportional to a known T (and its rewards): the estimated MDP is that MDP.
    truth = random_mdp(6, 2, gamma=0.9, branching=3, seed=1)
    transitions = np.asarray(truth.transitions)
    counts = TransitionCounts(6, 2, dense=dense)
    scale = 10**6
    for s, a, s_next in zip(*np.nonzero(transitions), strict=True):
        for _ in range(round(transitions[s, a, s_next] * 1000)):
            counts.observe(int(s), int(a), float(truth.rewards[s, a]), int(s_next))
    estimated = counts.to_mdp(0.9, smoothing=0.0)
    assert isinstance(estimated, TabularMDP) and estimated.is_sparse == (not dense)
    np.testing.assert_allclose(estimated.transitions, transitions, atol=1e-3)
    np.testing.assert_array_equal(estimated.rewards, truth.rewards)
    np.testing.assert_allclose(
        value_iteration(estimated).values, value_iteration(truth).values, atol=scale * 1e-9 + 0.05
    )


def test_to_mdp_hallway_exact_and_terminal() -> None:
    truth = hallway_mdp()
    counts = TransitionCounts(truth.num_states, truth.num_actions)
    for s in range(4):
        for a in range(2):
            s_next = int(np.argmax(truth.transitions[s, a]))
            terminated = bool(truth.terminal[s_next])
            counts.observe(s, a, float(truth.rewards[s, a]), s_next, terminated=terminated)
    estimated = counts.to_mdp(0.9, smoothing=0.0)
    assert estimated.terminal.tolist() == truth.terminal.tolist()
    np.testing.assert_array_equal(estimated.transitions[:4], truth.transitions[:4])
    np.testing.assert_allclose(value_iteration(estimated).values, value_iteration(truth).values)
    # Laplace (c = 1): each seen row puts 1 / (1 + 5) on every state plus 1 / (1 + 5) on s'.
    laplace = counts.to_mdp(0.9)
    assert laplace.transitions[0, 1, 1] == pytest.approx(2 / 6)
    assert laplace.transitions[0, 1, 3] == pytest.approx(1 / 6)


def test_to_mdp_rmax_self_loops() -> None:
    counts = TransitionCounts(3, 2)
    counts.observe(0, 0, 1.0, 1)
    unknown = counts.visits < 1
    mdp = counts.to_mdp(0.5, unknown=unknown, unknown_reward=10.0)
    assert mdp.transitions[2, 1, 2] == 1.0 and mdp.rewards[2, 1] == 10.0
    values = value_iteration(mdp).values
    assert values[2] == pytest.approx(10.0 / (1 - 0.5))  # R_max / (1 - gamma)


def test_to_mdp_bad_input() -> None:
    counts = TransitionCounts(3, 2)
    with pytest.raises(ValueError, match="unknown must be a bool mask of shape"):
        counts.to_mdp(0.9, unknown=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="gamma must be in"):
        counts.to_mdp(1.5)
    with pytest.raises(ValueError, match="num_states must be an integer >= 1; got 0"):
        TransitionCounts(0, 2)


def test_large_sparse_model_stays_sparse() -> None:
    num_states = 100_000
    counts = TransitionCounts(num_states, 4)
    assert not counts.dense
    for state in range(0, num_states, 1000):
        counts.observe(state, 1, 1.0, (state + 1) % num_states)
    mdp = counts.to_mdp(0.9, smoothing=0.0)
    assert mdp.is_sparse
    assert mdp.transition_matrix.nnz == num_states * 4  # one entry per row
    with pytest.raises(ValueError, match=r"smoothing=1\.0 would give every row"):
        counts.to_mdp(0.9)
    with pytest.raises(ValueError, match="use count_matrix"):
        _ = counts.counts


def test_save_arrays_round_trip() -> None:
    counts = TransitionCounts(4, 2)
    for s, a, r, s_next in [(0, 1, 1.0, 2), (0, 1, 3.0, 3), (2, 0, -1.0, 0)]:
        counts.observe(s, a, r, s_next, terminated=s_next == 3)
    again = TransitionCounts.from_arrays(4, 2, counts.to_arrays(), dense=None)
    np.testing.assert_array_equal(again.counts, counts.counts)
    np.testing.assert_array_equal(again.visits, counts.visits)
    np.testing.assert_array_equal(again.reward_estimate(), counts.reward_estimate())
    np.testing.assert_array_equal(again.terminal, counts.terminal)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 3), st.integers(0, 1), st.floats(-5, 5), st.integers(0, 3)),
        min_size=1,
        max_size=60,
    ),
    st.booleans(),
)
def test_counts_invariants(steps: list[tuple[int, int, float, int]], dense: bool) -> None:
    counts = TransitionCounts(4, 2, dense=dense)
    for state, action, reward, next_state in steps:
        counts.observe(state, action, reward, next_state)
    np.testing.assert_array_equal(counts.counts.sum(axis=2), counts.visits)
    assert counts.num_observations == len(steps)
    for state in range(4):
        for action in range(2):
            rewards = [r for s, a, r, _ in steps if (s, a) == (state, action)]
            if rewards:
                assert counts.reward_estimate()[state, action] == pytest.approx(np.mean(rewards))
    np.testing.assert_allclose(counts.to_mdp(0.9, smoothing=0.0).transitions.sum(axis=2), 1.0)
