import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.envs.bandits import (
    Bandit,
    BanditEnv,
    BernoulliBandit,
    ContextualBandit,
    GaussianBandit,
    LinearContextualBandit,
)


def test_bernoulli_means_rewards_and_optimum():
    bandit = BernoulliBandit([0.2, 0.7], seed=3)
    assert bandit.means.tolist() == [0.2, 0.7]
    assert bandit.optimal_mean == 0.7
    rewards = [bandit.pull(1) for _ in range(4000)]
    assert set(rewards) <= {0.0, 1.0}
    assert abs(np.mean(rewards) - 0.7) < 0.03


def test_general_bandit_means_and_sampling():
    bandit = Bandit([0.0, 1.0, 10.0], [[0.5, 0.5, 0.0], [0.9, 0.0, 0.1]], seed=1)
    assert np.allclose(bandit.means, [0.5, 1.0])
    assert bandit.optimal_mean == 1.0
    draws = np.array([bandit.pull(1) for _ in range(5000)])
    assert set(np.unique(draws)) <= {0.0, 10.0}
    assert abs(draws.mean() - 1.0) < 0.15
    batched = bandit.sample_rewards(np.zeros(20000, dtype=int), np.random.default_rng(0))
    assert abs(batched.mean() - 0.5) < 0.02 and set(np.unique(batched)) <= {0.0, 1.0}


def test_general_bandit_per_arm_reward_values():
    bandit = Bandit([[0.0, 2.0], [1.0, 3.0]], [[0.5, 0.5], [0.25, 0.75]])
    assert np.allclose(bandit.means, [1.0, 2.5])


@pytest.mark.parametrize(
    ("values", "probabilities", "message"),
    [
        ([0.0, 1.0], [[0.5, 0.4]], r"reward_probabilities\[0\] must sum to 1.*0\.9"),
        ([0.0, 1.0], [[1.1, -0.1]],
         r"reward_probabilities\[0, 1\] must be non-negative; got -0\.1"),
        ([0.0, np.nan], [[0.5, 0.5]], r"reward_values\[1\] must be finite; got nan"),
        ([0.0, 1.0, 2.0], [[0.5, 0.5]], r"must agree"),
        ([0.0, 1.0], [[0.5, np.inf]], r"reward_probabilities\[\(0, 1\)\] must be finite; got inf"),
        ([0.0, 1.0], [0.5, 0.5], r"reward_probabilities must be a non-empty 2-D array"),
    ],
)
def test_general_bandit_validation(values, probabilities, message):
    with pytest.raises(ValueError, match=message):
        Bandit(values, probabilities)


@pytest.mark.parametrize(
    ("means", "message"),
    [([0.5, 1.5], r"means\[1\] must be in \[0, 1\]; got 1\.5"),
     ([-0.1], r"means\[0\] must be in \[0, 1\]; got -0\.1"),
     ([], r"non-empty"), ([np.nan], r"means\[0\] must be finite")],
)
def test_bernoulli_validation(means, message):
    with pytest.raises(ValueError, match=message):
        BernoulliBandit(means)


def test_gaussian_bandit_and_validation():
    bandit = GaussianBandit([0.0, 5.0], std=[1.0, 2.0], seed=0)
    assert bandit.optimal_mean == 5.0
    assert abs(np.mean([bandit.pull(1) for _ in range(4000)]) - 5.0) < 0.15
    with pytest.raises(ValueError, match=r"std must be positive and finite; got -1\.0"):
        GaussianBandit([0.0], std=-1.0)


def test_pull_rejects_bad_arm():
    with pytest.raises(ValueError, match=r"arm must be in \[0, 1\]; got 2"):
        BernoulliBandit([0.1, 0.2]).pull(2)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.lists(st.floats(-0.5, 1.5, allow_nan=False), min_size=2, max_size=4),
        min_size=1, max_size=4,
    ).filter(lambda rows: len({len(row) for row in rows}) == 1)
)
def test_probability_rows_validated(rows):
    probabilities = np.array(rows)
    values = np.arange(probabilities.shape[1], dtype=float)
    sums_to_one = np.allclose(probabilities.sum(axis=1), 1, atol=1e-8, rtol=0)
    valid = (probabilities >= 0).all() and sums_to_one
    if valid:
        bandit = Bandit(values, probabilities)
        assert np.allclose(bandit.means, probabilities @ values)
    else:
        with pytest.raises(ValueError, match=r"reward_probabilities\[.*(non-negative|sum to 1)"):
            Bandit(values, probabilities)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.01, 1.0), min_size=1, max_size=5), st.integers(0, 3))
def test_normalised_rows_always_accepted(weights, extra):
    row = np.array(weights + [1.0] * extra)
    row = row / row.sum()
    Bandit(np.arange(row.size, dtype=float), [row])


def test_same_seed_same_rewards_and_different_seeds_differ():
    def rewards(seed):
        bandit = BernoulliBandit([0.5] * 3, seed=seed)
        return [bandit.pull(arm % 3) for arm in range(200)]

    assert rewards(4) == rewards(4)
    assert rewards(4) != rewards(5)
    bandit = BernoulliBandit([0.5], seed=9)
    first = [bandit.pull(0) for _ in range(50)]
    bandit.reseed(9)
    assert [bandit.pull(0) for _ in range(50)] == first


def test_contextual_bandit_means_and_contexts():
    bandit = ContextualBandit([[0.1, 0.9], [0.8, 0.2]], [0.25, 0.75], seed=2)
    assert bandit.means.shape == (2, 2)
    assert bandit.optimal_mean == pytest.approx(0.25 * 0.9 + 0.75 * 0.8)
    contexts = [bandit.draw_context() for _ in range(4000)]
    assert abs(np.mean(contexts) - 0.75) < 0.03
    assert bandit.pull(0, 1) in (0.0, 1.0)
    with pytest.raises(ValueError, match=r"context must be in \[0, 1\]; got 5"):
        bandit.pull(0, 5)
    with pytest.raises(ValueError, match=r"context_probabilities\[0\] must sum to 1"):
        ContextualBandit([[0.1], [0.2]], [0.5, 0.6])
    mixed = ContextualBandit([GaussianBandit([0.0, 1.0]), BernoulliBandit([0.3, 0.2])])
    assert mixed.means.tolist() == [[0.0, 1.0], [0.3, 0.2]]


def test_linear_contextual_bandit():
    bandit = LinearContextualBandit.random(3, 4, num_contexts=10, seed=1)
    assert bandit.means.shape == (10, 3)
    context = bandit.draw_context()
    assert context.shape == (4,)
    assert np.allclose(bandit.context_means(context), bandit.arm_parameters @ context)
    assert bandit.optimal_mean == pytest.approx(bandit.means.max(axis=1).mean())
    message = r"features have dimension 2 but arm_parameters have dimension 3"
    with pytest.raises(ValueError, match=message):
        LinearContextualBandit(np.ones((2, 3)), np.ones((4, 2)))


@pytest.mark.parametrize(
    "bandit",
    [BernoulliBandit([0.1, 0.9]), ContextualBandit([[0.1, 0.9], [0.5, 0.4]]),
     LinearContextualBandit.random(2, 3, num_contexts=5)],
    ids=["k-armed", "contextual", "linear"],
)
def test_gym_wrapper_passes_check_env(bandit):
    env = BanditEnv(bandit)
    check_env(env, skip_render_check=True)
    observation, _ = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert terminated and not truncated and isinstance(reward, float)
