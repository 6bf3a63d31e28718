import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rlcore.deep.replay import ReplayBuffer  # noqa: E402


def filled(capacity, count, seed=0):
    buffer = ReplayBuffer.for_spaces(
        capacity, gym.spaces.Discrete(10**6), gym.spaces.Discrete(2), seed=seed
    )
    for t in range(count):
        buffer.add(t, t % 2, float(t), t + 1, t % 7 == 0)
    return buffer


@settings(max_examples=30, deadline=None)
@given(capacity=st.integers(1, 20), count=st.integers(0, 60))
def test_keeps_exactly_the_k_most_recent_and_never_grows_past_capacity(capacity, count):
    buffer = filled(capacity, count)
    assert len(buffer) == min(capacity, count)
    kept = buffer.storage["observations"][: len(buffer)]
    assert sorted(kept.tolist()) == list(range(max(0, count - capacity), count))
    assert buffer.storage["observations"].shape[0] == capacity
    rows = buffer.storage["observations"] == 5
    if 5 in kept:  # the whole experience is kept together
        assert buffer.storage["next_observations"][rows][0] == 6
        assert buffer.storage["rewards"][rows][0] == 5.0


def test_samples_uniformly():
    from scipy.stats import chisquare

    buffer = filled(50, 80, seed=123)  # holds 30 .. 79
    counts = np.bincount(buffer.sample(50_000).observations - 30, minlength=50)
    assert counts.sum() == 50_000 and counts.min() > 0
    assert chisquare(counts).pvalue > 0.01


def test_sampled_experiences_are_consistent():
    batch = filled(16, 40).sample(64)
    np.testing.assert_array_equal(batch.next_observations, batch.observations + 1)
    np.testing.assert_array_equal(batch.rewards, batch.observations.astype(np.float32))
    np.testing.assert_array_equal(
        batch.terminated, (batch.observations % 7 == 0).astype(np.float32)
    )
    assert batch.actions.shape == (64,)


def test_same_seed_same_samples():
    first = filled(10, 20, seed=5).sample(8).observations
    second = filled(10, 20, seed=5).sample(8).observations
    third = filled(10, 20, seed=6).sample(8).observations
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first, third)


def test_memory_is_computed_up_front_and_refused_over_the_budget():
    space = gym.spaces.Box(0.0, 1.0, shape=(84, 84, 4))
    need = ReplayBuffer.memory_bytes(1_000_000, (84, 84, 4), np.float32, (), np.int64)
    assert need > 2**30
    with pytest.raises(ValueError, match=r"capacity 1000000 needs \d+ bytes"):
        ReplayBuffer.for_spaces(1_000_000, space, gym.spaces.Discrete(4))


def test_box_items_lazily_laid_out():
    buffer = ReplayBuffer(4, seed=0)
    buffer.add(np.array([0.1, 0.2]), np.array([0.5]), 1.0, np.array([0.3, 0.4]), False)
    assert buffer.storage["observations"].shape == (4, 2)
    assert buffer.storage["actions"].dtype == np.float32


@pytest.mark.parametrize("reward", [float("nan"), float("inf")])
def test_non_finite_rewards_are_refused_naming_the_value(reward):
    with pytest.raises(ValueError, match=repr(reward)):
        filled(4, 0).add(0, 0, reward, 1, False)


@pytest.mark.parametrize("capacity", [0, -1, 2.5, True])
def test_bad_capacity(capacity):
    with pytest.raises(ValueError, match=repr(capacity)):
        ReplayBuffer(capacity)


def test_empty_buffer_cannot_be_sampled():
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(3).sample(1)


def test_restore_round_trip():
    buffer = filled(8, 13, seed=1)
    copy = ReplayBuffer.for_spaces(8, gym.spaces.Discrete(10**6), gym.spaces.Discrete(2))
    copy.restore(buffer.state_arrays(), buffer.state_metadata())
    assert (copy.position, len(copy)) == (buffer.position, len(buffer))
    np.testing.assert_array_equal(copy.sample(5).observations, buffer.sample(5).observations)


def test_uniform_batches_carry_their_rows_and_unit_weights():
    buffer = filled(10, 25, seed=2)
    batch = buffer.sample(16, beta=0.4)
    np.testing.assert_array_equal(batch.observations, buffer.storage["observations"][batch.indices])
    np.testing.assert_array_equal(batch.weights, np.ones(16, dtype=np.float32))
    assert batch.weights.dtype == np.float32 and buffer.sum_tree is None
    again = filled(10, 25, seed=2)  # the rows drawn are those sample_indices draws
    np.testing.assert_array_equal(batch.indices, again.sample_indices(16))
    assert "priorities" not in buffer.state_arrays()
    assert "max_priority" not in buffer.state_metadata()
