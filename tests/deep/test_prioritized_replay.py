"""Proportional prioritized replay (Schaul et al., 2016): the sum-tree, the buffer, DQN."""

import math
import re

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from click.testing import CliRunner  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rlcore.cli import main  # noqa: E402
from rlcore.deep import DQN, DQNConfig  # noqa: E402
from rlcore.deep.losses import huber, squared_error  # noqa: E402
from rlcore.deep.replay import ReplayBuffer  # noqa: E402
from rlcore.deep.sumtree import PENDING_LIMIT, MinTree, SumTree, tree_bytes  # noqa: E402
from rlcore.envs import ChainEnv  # noqa: E402
from rlcore.evaluation.metrics import ExactReference  # noqa: E402
from rlcore.experiments.experiment_file import parse_experiment  # noqa: E402
from rlcore.experiments.spec import expand_runs  # noqa: E402

# -- the sum-tree ----------------------------------------------------------------------------


def test_sum_tree_by_hand_with_padding():
    tree = SumTree(5)  # L = 8 leaves, 3 of them padding
    assert (tree.leaf_offset, tree.depth, tree.nodes.shape) == (8, 3, (16,))
    tree.update([0, 1, 2, 3, 4], [1.0, 2.0, 3.0, 4.0, 5.0])
    # level 1: (1+2, 3+4, 5+0, 0+0); level 2: (3+7, 5+0); root 15
    assert tree.nodes[4:8].tolist() == [3.0, 7.0, 5.0, 0.0]
    assert tree.nodes[2:4].tolist() == [10.0, 5.0]
    assert tree.total == 15.0
    # prefix sums 1, 3, 6, 10, 15: u in [0, 1) -> 0, [1, 3) -> 1, [3, 6) -> 2, ...
    u = [0.0, 0.5, 1.0, 2.999, 3.0, 5.5, 6.0, 9.999, 10.0, 14.999]
    assert tree.find(u).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]


def test_empty_leaves_are_never_found():
    tree = SumTree(6)
    tree.update([0, 1, 2, 3, 4, 5], [0.0, 2.0, 0.0, 0.0, 1.0, 0.0])
    assert tree.find([0.0, 1.999, 2.0, 2.999]).tolist() == [1, 1, 4, 4]


def test_a_prefix_sum_rounded_to_the_total_lands_on_the_last_positive_leaf():
    tree = SumTree(4)
    tree.update([0, 1], [0.1, 0.2])  # 0.1 + 0.2 rounds up to 0.30000000000000004
    total = tree.total
    assert tree.nodes[2] == total and tree.nodes[3] == 0.0
    # at the root u = total >= the left sum, and the right subtree is empty
    assert tree.find([total, np.nextafter(total, 1.0), 10.0]).tolist() == [1, 1, 1]


def test_update_keeps_the_last_of_repeated_indices_and_matches_a_rebuild():
    tree = SumTree(7)
    tree.update([3, 1, 3, 6], [5.0, 2.0, 1.0, 4.0])
    assert tree.leaves.tolist() == [0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 4.0]
    rebuilt = SumTree(7)
    rebuilt.assign(tree.leaves.copy())
    np.testing.assert_array_equal(rebuilt.nodes, tree.nodes)


def test_lazy_writes_are_applied_before_any_read():
    tree = SumTree(3000)
    for index in range(PENDING_LIMIT + 10):
        tree.write(index, 1.0)
    assert tree.total == PENDING_LIMIT + 10
    minimum = MinTree(4)
    minimum.write(2, 3.0)
    minimum.write(0, 5.0)
    assert minimum.minimum == 3.0 and math.isinf(MinTree(4).minimum)


def test_indices_outside_the_tree_are_refused_naming_them():
    with pytest.raises(ValueError, match=r"leaf index 4 is outside \[0, 4\)"):
        SumTree(4).update([1, 4], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"total is 0\.0"):
        SumTree(4).find([0.0])


@settings(max_examples=60, deadline=None)
@given(
    priorities=st.lists(st.integers(0, 50), min_size=1, max_size=70).filter(any),
    fractions=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=30),
)
def test_find_is_searchsorted_on_the_cumulative_sums(priorities, fractions):
    """Integer priorities make every sum exact, so the comparison is exact too."""
    leaves = np.array(priorities, dtype=np.float64) / 8.0  # dyadic: still exact
    tree = SumTree(len(leaves))
    tree.update(np.arange(len(leaves)), leaves)
    cumulative = np.cumsum(leaves)
    assert tree.total == cumulative[-1]
    u = np.floor(np.array(fractions) * cumulative[-1] * 8.0) / 8.0  # on and off boundaries
    expected = np.searchsorted(cumulative, u, side="right")
    np.testing.assert_array_equal(tree.find(u), expected)
    minimum = MinTree(len(leaves))
    minimum.update(np.arange(len(leaves)), leaves)
    assert minimum.minimum == leaves.min()


@settings(max_examples=60, deadline=None)
@given(
    priorities=st.lists(st.floats(1e-3, 1e3), min_size=1, max_size=200),
    fractions=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=30),
)
def test_find_agrees_with_searchsorted_on_random_float_priorities(priorities, fractions):
    """Sums of floats round differently in a tree and in np.cumsum, so prefix sums within
    1e-9 of the total of a boundary are left out; every other one must agree exactly."""
    leaves = np.array(priorities)
    tree = SumTree(len(leaves))
    tree.update(np.arange(len(leaves)), leaves)
    cumulative = np.cumsum(leaves)
    assert tree.total == pytest.approx(cumulative[-1], rel=1e-12)
    u = np.array(fractions) * cumulative[-1]
    gaps = np.abs(u[:, None] - cumulative[None, :]).min(axis=1)
    clear = gaps > 1e-9 * cumulative[-1]
    expected = np.searchsorted(cumulative, u[clear], side="right")
    np.testing.assert_array_equal(tree.find(u[clear]), expected)
    assert (tree.find(u) < len(leaves)).all()  # never a padding leaf


@settings(max_examples=30, deadline=None)
@given(
    capacity=st.integers(1, 40),
    updates=st.lists(
        st.tuples(st.lists(st.integers(0, 39), min_size=1, max_size=8),
                  st.floats(0.0, 100.0)),
        max_size=12,
    ),
)
def test_any_sequence_of_updates_gives_the_tree_of_its_leaves(capacity, updates):
    tree, minimum = SumTree(capacity), MinTree(capacity)
    for indices, value in updates:
        indices = [i % capacity for i in indices]
        tree.update(indices, value)
        minimum.update(indices, value)
    fresh, fresh_minimum = SumTree(capacity), MinTree(capacity)
    fresh.assign(tree.leaves.copy())
    fresh_minimum.assign(minimum.leaves.copy())
    np.testing.assert_array_equal(fresh.nodes, tree.nodes)  # bit for bit: no drift
    np.testing.assert_array_equal(fresh_minimum.nodes, minimum.nodes)


# -- the buffer ------------------------------------------------------------------------------


def settled(tree):
    """The tree's nodes with every pending leaf write applied."""
    tree.flush()
    return tree.nodes


def prioritized(capacity, count, *, seed=0, **options):
    buffer = ReplayBuffer.for_spaces(
        capacity, gym.spaces.Discrete(10**6), gym.spaces.Discrete(2), seed=seed,
        prioritized=True, **options,
    )
    for t in range(count):
        buffer.add(t, t % 2, float(t), t + 1, False)
    return buffer


def test_new_items_get_the_largest_priority_seen_so_far_one_at_the_start():
    buffer = prioritized(5, 2, alpha=0.5, eps=1e-6)
    np.testing.assert_array_equal(buffer.sum_tree.leaves, [1.0, 1.0, 0.0, 0.0, 0.0])
    buffer.update_priorities([0, 1], [3.0, -8.0])  # p = |delta| + eps
    assert buffer.max_priority == 8.0 + 1e-6
    buffer.update_priorities([0, 1], [0.5, 0.5])  # the largest seen so far stays
    buffer.add(7, 0, 0.0, 8, False)
    assert buffer.sum_tree.leaves[2] == (8.0 + 1e-6) ** 0.5
    assert buffer.sum_tree.total == pytest.approx(2 * (0.5 + 1e-6) ** 0.5 + (8.0 + 1e-6) ** 0.5)


def test_importance_weights_by_hand_on_three_items():
    """alpha = 1, eps = 1: p = (2, 4, 8), P = (2, 4, 8) / 14, N = 3.

    w_i = (N P(i))^-beta / max_k (N P(k))^-beta; with beta = 1/2 the largest weight is the
    least-priority row's, (6/14)^-1/2, so w = (1, (6/12)^1/2, (6/24)^1/2) = (1, 0.7071, 0.5).
    """
    buffer = prioritized(3, 3, alpha=1.0, eps=1.0)
    buffer.update_priorities([0, 1, 2], [1.0, -3.0, 7.0])
    probabilities = np.array([2.0, 4.0, 8.0]) / 14.0
    raw = (3 * probabilities) ** -0.5
    expected = raw / raw.max()
    weights = buffer.importance_weights([0, 1, 2], beta=0.5)
    np.testing.assert_allclose(weights, [1.0, math.sqrt(0.5), 0.5], rtol=1e-7)
    np.testing.assert_allclose(weights, expected, rtol=1e-7)
    assert weights.dtype == np.float32
    # the max is the window's, not the batch's: row 2 alone still weighs 0.5
    np.testing.assert_allclose(buffer.importance_weights([2], beta=0.5), [0.5])
    np.testing.assert_array_equal(buffer.importance_weights([0, 1, 2], beta=0.0), [1, 1, 1])
    # alpha = 1/2: leaves p^1/2 = (1, 2, 4) for p = (1, 4, 16); beta = 1: w = (1, 1/2, 1/4)
    halves = prioritized(3, 3, alpha=0.5, eps=1.0)
    halves.update_priorities([0, 1, 2], [0.0, 3.0, 15.0])
    np.testing.assert_array_equal(halves.sum_tree.leaves, [1.0, 2.0, 4.0])
    np.testing.assert_array_equal(halves.importance_weights([0, 1, 2], beta=1.0), [1, 0.5, 0.25])


def test_sampling_frequencies_follow_p_to_the_alpha():
    """Chi-square of the counts of 2,000 stratified batches against n P(i) = n p_i^a / sum.

    The bound is the 0.999 quantile of chi-square with 9 degrees of freedom (27.9); the same
    counts are far outside it against the two wrong rules (p_i itself, and uniform).
    """
    from scipy.stats import chi2

    alpha, errors = 0.6, np.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 13.0, 0.5, 0.25, 4.0])
    buffer = prioritized(10, 10, seed=7, alpha=alpha, eps=0.1)
    buffer.update_priorities(np.arange(10), errors)
    counts = np.zeros(10)
    for _ in range(2000):
        np.add.at(counts, buffer.sample_indices(32), 1)
    priorities = errors + 0.1

    def statistic(probabilities):
        expected = counts.sum() * probabilities / probabilities.sum()
        return float(((counts - expected) ** 2 / expected).sum())

    bound = chi2.ppf(0.999, df=9)
    assert statistic(priorities**alpha) < bound
    assert statistic(priorities) > 10 * bound
    assert statistic(np.ones(10)) > 10 * bound


def test_alpha_zero_is_uniform_with_weights_one():
    buffer = prioritized(4, 4, alpha=0.0)
    buffer.update_priorities([0, 1, 2, 3], [0.0, 1.0, 10.0, 100.0])
    np.testing.assert_array_equal(buffer.sum_tree.leaves, [1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(buffer.importance_weights([0, 3], beta=1.0), [1.0, 1.0])


def test_stratified_draws_one_row_per_segment():
    buffer = prioritized(4, 4, alpha=1.0, eps=1.0)
    buffer.update_priorities([0, 1, 2, 3], [0.0, 0.0, 0.0, 0.0])  # equal: segment j is row j
    for _ in range(20):
        assert buffer.sample_indices(4).tolist() == [0, 1, 2, 3]


def test_overwriting_the_oldest_row_replaces_its_priority():
    buffer = prioritized(3, 3, alpha=1.0, eps=0.5)
    buffer.update_priorities([0, 1, 2], [0.0, 4.5, 1.5])  # p = 0.5, 5, 2; max 5
    assert buffer.min_tree.minimum == 0.5
    buffer.add(3, 1, 3.0, 4, False)  # over row 0, the least priority
    np.testing.assert_array_equal(buffer.sum_tree.leaves, [5.0, 5.0, 2.0])
    assert (buffer.sum_tree.total, buffer.min_tree.minimum) == (12.0, 2.0)
    assert buffer.storage["observations"].tolist() == [3, 1, 2] and len(buffer) == 3
    batch = buffer.sample(6, beta=1.0)  # the weights see the new minimum
    np.testing.assert_allclose(batch.weights, 2.0 / buffer.sum_tree.leaves[batch.indices])
    np.testing.assert_array_equal(batch.observations, buffer.storage["observations"][batch.indices])


def test_rows_not_yet_filled_are_never_drawn():
    buffer = prioritized(100, 3)
    assert set(buffer.sample_indices(500).tolist()) <= {0, 1, 2}


def test_priority_updates_are_checked():
    buffer = prioritized(4, 2)
    with pytest.raises(ValueError, match="TD error nan is not finite"):
        buffer.update_priorities([0, 1], [1.0, float("nan")])
    with pytest.raises(ValueError, match="row 3 is not a filled row"):
        buffer.update_priorities([3], [1.0])
    with pytest.raises(ValueError, match="needs a prioritized buffer"):
        ReplayBuffer(4).update_priorities([0], [1.0])


def test_the_memory_budget_counts_the_priorities():
    layout = ((4,), np.float32, (), np.int64)
    uniform = ReplayBuffer.memory_bytes(1000, *layout)
    assert uniform == 1000 * (2 * 16 + 8 + 4 + 4)
    assert tree_bytes(1000) == 2 * 1024 * 8  # L = 1024 leaves, 2L float64 nodes
    assert ReplayBuffer.memory_bytes(1000, *layout, prioritized=True) == uniform + 2 * 2 * 1024 * 8
    box, actions = gym.spaces.Box(-1.0, 1.0, shape=(4,)), gym.spaces.Discrete(2)
    ReplayBuffer.for_spaces(1000, box, actions, memory_limit=uniform)  # fits without trees
    with pytest.raises(ValueError, match=r"capacity 1000 needs 80768 bytes .* memory_limit=48000"):
        ReplayBuffer.for_spaces(1000, box, actions, memory_limit=uniform, prioritized=True)
    with pytest.raises(ValueError, match="80768 bytes"):
        DQN(gym.make("CartPole-v1"), buffer_size=1000, prioritized_replay=True,
            memory_limit=uniform)


def test_restore_keeps_priorities_max_and_generator():
    buffer = prioritized(8, 13, seed=1, alpha=0.7)
    buffer.update_priorities(buffer.sample_indices(6), np.linspace(-3.0, 9.0, 6))
    buffer.add(99, 0, 0.0, 100, False)  # a pending write, not yet in the tree's inner nodes
    copy = ReplayBuffer.for_spaces(
        8, gym.spaces.Discrete(10**6), gym.spaces.Discrete(2), prioritized=True, alpha=0.7
    )
    arrays = {name: array.copy() for name, array in buffer.state_arrays().items()}
    copy.restore(arrays, buffer.state_metadata())
    assert copy.max_priority == buffer.max_priority == 9.0 + 1e-6
    np.testing.assert_array_equal(settled(copy.sum_tree), settled(buffer.sum_tree))
    np.testing.assert_array_equal(settled(copy.min_tree), settled(buffer.min_tree))
    first, second = buffer.sample(5, beta=0.6), copy.sample(5, beta=0.6)
    np.testing.assert_array_equal(first.indices, second.indices)
    np.testing.assert_array_equal(first.weights, second.weights)


def test_restore_refuses_bad_priorities():
    buffer = prioritized(4, 3)
    arrays, metadata = buffer.state_arrays(), buffer.state_metadata()
    for bad, message in (
        (np.array([1.0, 0.0, 1.0]), "saved priority 0.0 is not a positive"),
        (np.array([1.0, np.nan, 1.0]), "saved priority nan"),
        (np.ones(2), r"shape \(2,\)"),
    ):
        with pytest.raises(ValueError, match=message):
            prioritized(4, 0).restore({**arrays, "priorities": bad}, metadata)
    with pytest.raises(ValueError, match="the saved buffer is prioritized; this one is not"):
        ReplayBuffer.for_spaces(4, gym.spaces.Discrete(10**6), gym.spaces.Discrete(2)).restore(
            arrays, metadata
        )
    with pytest.raises(ValueError, match="max_priority must be"):
        prioritized(4, 0).restore(arrays, {**metadata, "max_priority": -1.0})


# -- the losses ------------------------------------------------------------------------------


def test_weighted_losses_by_hand_and_unweighted_unchanged():
    q, y, w = torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0]), torch.tensor([1.0, 0.5])
    assert squared_error(q, y, w).item() == (1.0 * 1.0 + 0.5 * 4.0) / 2
    assert huber(q, y, w).item() == (1.0 * 0.5 + 0.5 * 1.5) / 2
    ones = torch.ones(2)
    assert torch.equal(squared_error(q, y, ones), squared_error(q, y))
    assert torch.equal(huber(q, y, ones), huber(q, y))


# -- DQN -------------------------------------------------------------------------------------

CHAIN = {
    "gamma": 0.9,
    "net_arch": (32,),
    "learning_rate": 3e-3,
    "learning_starts": 200,
    "train_freq": 1,
    "gradient_steps": 1,
    "learning_rate_final": None,
    "batch_size": 32,
    "target_update_interval": 100,
    "exploration_fraction": 0.5,
    "horizon": 1500,
    "prioritized_replay": True,
}

CARTPOLE_SMALL = {
    "learning_starts": 100,
    "train_freq": 16,
    "gradient_steps": 4,
    "batch_size": 16,
    "target_update_interval": 16,
    "buffer_size": 300,  # overwritten within the run
    "net_arch": (8,),
    "horizon": 1200,
    "prioritized_replay": True,
}


@pytest.mark.parametrize("loss", ["squared", "huber"])
def test_dqn_with_prioritized_replay_solves_a_small_chain(loss):
    env = ChainEnv(6, gamma=0.9)
    agent = DQN(env, seed=0, loss=loss, **CHAIN).learn(1500)
    assert ExactReference(env.mdp).gap([agent.predict(s) for s in range(6)]) < 1e-6
    assert agent.replay_buffer.min_tree.minimum < 1.0  # the TD errors did set priorities


def test_each_gradient_step_draws_from_the_priorities_the_previous_step_left(monkeypatch):
    agent = DQN(ChainEnv(5, gamma=0.9), seed=1, **{**CHAIN, "gradient_steps": 3,
                                                    "train_freq": 4, "learning_starts": 40})
    calls, buffer = [], agent.replay_buffer
    sample, update = buffer.sample_indices, buffer.update_priorities
    weights_seen, loss = [], agent.loss_function

    def spy_sample(count):
        calls.append(("sample", count))
        return sample(count)

    def spy_update(rows, errors):
        calls.append(("update", len(rows)))
        return update(rows, errors)

    def spy_loss(q, targets, weights=None):
        weights_seen.append(weights)
        return loss(q, targets, weights)

    monkeypatch.setattr(buffer, "sample_indices", spy_sample)
    monkeypatch.setattr(buffer, "update_priorities", spy_update)
    agent.loss_function = spy_loss
    agent.learn(44)  # one round of 3 steps, at step 44
    assert calls == [("sample", 32), ("update", 32)] * 3
    assert len(weights_seen) == 3 and all(w is not None and w.shape == (32,) for w in weights_seen)
    assert all(float(w.max()) <= 1.0 for w in weights_seen)


def test_td_errors_set_the_priorities_of_the_rows_drawn(monkeypatch):
    agent = DQN(ChainEnv(5, gamma=0.9), seed=2, **{**CHAIN, "learning_starts": 40})
    seen = {}
    update = agent.replay_buffer.update_priorities

    def spy_update(rows, errors):
        seen["rows"], seen["errors"] = np.array(rows), np.array(errors)
        update(rows, errors)

    monkeypatch.setattr(agent.replay_buffer, "update_priorities", spy_update)
    agent.learn(41)
    leaves = agent.replay_buffer.sum_tree.leaves
    rows, errors = seen["rows"], seen["errors"]
    last = {row: error for row, error in zip(rows.tolist(), errors.tolist(), strict=True)}
    assert len(last) > 1
    for row, error in last.items():
        assert leaves[row] == pytest.approx((abs(error) + 1e-6) ** 0.6, rel=1e-12)


def test_beta_anneals_over_the_horizon_not_the_budget():
    agent = DQN(ChainEnv(4), seed=0, **{**CHAIN, "horizon": 1000, "learning_starts": 5000})
    assert agent.prioritized_replay_beta == 0.4
    agent.learn(250)
    assert agent.prioritized_replay_beta == pytest.approx(0.4 + 0.6 * 0.25)
    agent.learn(250)
    assert agent.prioritized_replay_beta == pytest.approx(0.7)
    agent.learn(600)
    assert agent.prioritized_replay_beta == 1.0


def test_learning_in_pieces_equals_learning_at_once(deterministic_torch, assert_same_learner):
    whole = DQN(gym.make("CartPole-v1"), seed=3, **CARTPOLE_SMALL).learn(1200)
    pieces = DQN(gym.make("CartPole-v1"), seed=3, **CARTPOLE_SMALL).learn(517)
    pieces.learn(683)
    assert_same_learner(whole, pieces)


def test_save_load_and_continue_equals_an_unbroken_run(
    tmp_path, deterministic_torch, assert_same_learner
):
    unbroken = DQN(gym.make("CartPole-v1"), seed=4, **CARTPOLE_SMALL).learn(1200)
    path = tmp_path / "per.safetensors"
    stopped = DQN(gym.make("CartPole-v1"), seed=4, **CARTPOLE_SMALL).learn(613)
    assert stopped.progress.observation is not None  # mid-episode, mid-schedule
    stopped.save(path)
    resumed = DQN.load(path)
    np.testing.assert_array_equal(
        settled(resumed.replay_buffer.sum_tree), settled(stopped.replay_buffer.sum_tree)
    )
    assert resumed.replay_buffer.max_priority == stopped.replay_buffer.max_priority
    resumed.learn(587)
    assert_same_learner(unbroken, resumed)
    np.testing.assert_array_equal(
        settled(resumed.replay_buffer.min_tree), settled(unbroken.replay_buffer.min_tree)
    )


def test_a_saved_file_is_loaded_within_the_callers_memory_limit(tmp_path):
    path = tmp_path / "per.safetensors"
    DQN(ChainEnv(4), seed=0, buffer_size=1000, **CHAIN).learn(50).save(path)
    DQN.load(path, env=ChainEnv(4))
    uniform_need = ReplayBuffer.memory_bytes(1000, (), np.int64, (), np.int64)
    with pytest.raises(ValueError, match="memory_limit"):
        DQN.load(path, env=ChainEnv(4), memory_limit=uniform_need)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("prioritized_replay", 1),
        ("prioritized_replay", "yes"),
        ("prioritized_replay_alpha", 1.5),
        ("prioritized_replay_alpha", -0.1),
        ("prioritized_replay_beta0", 2.0),
        ("prioritized_replay_beta0", float("nan")),
        ("prioritized_replay_eps", 0.0),
        ("prioritized_replay_eps", -1e-6),
        ("prioritized_replay_eps", float("inf")),
    ],
)
def test_bad_prioritized_settings_are_refused_naming_the_value(name, value):
    with pytest.raises(ValueError, match=f"{name} must be .*; got {re.escape(repr(value))}"):
        DQNConfig(**{name: value})
    with pytest.raises(ValueError, match=re.escape(repr(value))):
        DQN(ChainEnv(4), **{name: value})


@pytest.mark.parametrize(
    ("keyword", "value"), [("alpha", 1.5), ("eps", 0.0), ("prioritized", "no")]
)
def test_the_buffer_refuses_bad_settings_naming_the_value(keyword, value):
    with pytest.raises(ValueError, match=f"{keyword} must be .*; got {re.escape(repr(value))}"):
        ReplayBuffer(4, **{keyword: value})
    with pytest.raises(ValueError, match=r"beta must be a number in \[0, 1\]; got 1.5"):
        prioritized(4, 2).importance_weights([0], beta=1.5)


def test_the_settings_reach_the_command_line_and_experiment_files():
    result = CliRunner().invoke(main, ["train", "dqn", "--help"])
    for option in ("--prioritized-replay / --no-prioritized-replay", "--prioritized-replay-alpha",
                   "--prioritized-replay-beta0", "--prioritized-replay-eps"):
        assert option in result.output, option
    experiment = parse_experiment(
        '[[grid]]\nenv = { id = "CartPole-v1" }\nbudget = { steps = 100 }\n'
        '[[grid.learner]]\nname = "dqn"\nprioritized_replay = true\n'
        "prioritized_replay_alpha = [0.5, 0.7]\nprioritized_replay_eps = 1e-4\n"
    )
    configs = {run.config for run in expand_runs(experiment)}
    assert {(c.prioritized_replay, c.prioritized_replay_alpha, c.prioritized_replay_eps)
            for c in configs} == {(True, 0.5, 1e-4), (True, 0.7, 1e-4)}
