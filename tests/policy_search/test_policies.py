import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlcore.policy_search import (
    LinearGaussianPolicy,
    LinearSoftmaxPolicy,
    TabularSoftmaxPolicy,
    make_policy,
    policy_class,
)
from rlcore.policy_search.policies import sample_categorical

finite = st.floats(-3.0, 3.0, allow_nan=False)


def numerical_gradient(policy, observation, action, h=1e-6):
    theta = policy.parameters
    gradient = np.zeros_like(theta)
    for i in range(theta.size):
        for sign in (1.0, -1.0):
            shifted = theta.copy()
            shifted[i] += sign * h
            policy.parameters = shifted
            gradient[i] += sign * policy.log_prob(observation, action) / (2 * h)
    policy.parameters = theta
    return gradient


@settings(max_examples=25, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6), st.integers(0, 1), st.integers(0, 2))
def test_tabular_softmax_gradient_matches_finite_differences(theta, state, action):
    policy = TabularSoftmaxPolicy(2, 3)
    policy.parameters = theta
    expected = numerical_gradient(policy, state, action)
    np.testing.assert_allclose(policy.grad_log_prob(state, action), expected, atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(finite, min_size=9, max_size=9),
    st.lists(finite, min_size=2, max_size=2),
    st.integers(0, 2),
)
def test_linear_softmax_gradient_matches_finite_differences(theta, observation, action):
    policy = LinearSoftmaxPolicy(2, 3)
    policy.parameters = theta
    expected = numerical_gradient(policy, observation, action)
    np.testing.assert_allclose(policy.grad_log_prob(observation, action), expected, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(finite, min_size=8, max_size=8),
    st.lists(finite, min_size=2, max_size=2),
    st.lists(finite, min_size=2, max_size=2),
)
def test_linear_gaussian_gradient_matches_finite_differences(theta, observation, action):
    policy = LinearGaussianPolicy(2, 2)  # W (3, 2) and log_std (2,)
    theta = np.asarray(theta)
    theta[-2:] = np.clip(theta[-2:], -1.0, 1.0)
    policy.parameters = theta
    expected = numerical_gradient(policy, observation, action)
    np.testing.assert_allclose(
        policy.grad_log_prob(observation, action), expected, rtol=1e-5, atol=1e-5
    )


def test_score_is_the_weighted_sum_of_gradients():
    rng = np.random.default_rng(0)
    policy = LinearSoftmaxPolicy(3, 2)
    policy.parameters = rng.normal(size=policy.num_parameters)
    observations = rng.normal(size=(5, 3))
    actions = [0, 1, 1, 0, 1]
    weights = rng.normal(size=5)
    triples = zip(observations, actions, weights, strict=True)
    expected = sum(w * policy.grad_log_prob(o, a) for o, a, w in triples)
    np.testing.assert_allclose(policy.score(observations, actions, weights), expected)


def test_gaussian_density_integrates_to_one():
    policy = LinearGaussianPolicy(1, 1, log_std=np.log(0.5))
    policy.parameters = [0.3, 0.2, np.log(0.5)]
    grid = np.linspace(-5, 5, 4001)
    values = [policy.density([1.0], [a]) for a in grid]
    assert np.trapezoid(values, grid) == pytest.approx(1.0, abs=1e-6)


def test_probabilities_sum_to_one_and_sampling_follows_them():
    policy = TabularSoftmaxPolicy(1, 3)
    policy.parameters = [0.0, 1.0, 2.0]
    probabilities = policy.probabilities(0)
    assert probabilities.sum() == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    counts = np.bincount([policy.sample(0, rng) for _ in range(20_000)], minlength=3)
    np.testing.assert_allclose(counts / 20_000, probabilities, atol=0.015)
    assert policy.mode(0) == 2


def test_sampling_inverts_the_distribution_with_one_uniform():
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    assert sample_categorical(np.array([0.2, 0.8]), rng_a) == int(rng_b.random() >= 0.2)


def test_for_env_sizes_the_policies():
    cartpole = gym.make("CartPole-v1")
    assert make_policy("linear_softmax", cartpole).num_parameters == 10
    assert make_policy("auto", gym.make("Pendulum-v1")).num_parameters == 4 + 1
    assert make_policy("auto", gym.make("FrozenLake-v1")).num_parameters == 64
    one_hot = LinearSoftmaxPolicy.for_env(gym.make("FrozenLake-v1"))
    assert one_hot.features(3).tolist() == np.eye(16)[3].tolist()


@pytest.mark.parametrize("name", ["tabular_softmax", "linear_softmax"])
def test_a_box_action_space_given_to_a_softmax_policy_raises(name):
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match=r"Discrete action space.*Box"):
        policy_class(name).for_env(env)


def test_a_discrete_action_space_given_to_a_gaussian_policy_raises():
    with pytest.raises(ValueError, match="Box action space; got Discrete"):
        LinearGaussianPolicy.for_env(gym.make("CartPole-v1"))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_parameters_raise_naming_the_value(bad):
    policy = LinearSoftmaxPolicy(2, 2)
    theta = np.zeros(6)
    theta[4] = bad
    with pytest.raises(ValueError, match=rf"finite; got {float(bad)!r} at index 4"):
        policy.parameters = theta


def test_wrong_parameter_shape_and_unknown_names_raise():
    with pytest.raises(ValueError, match="must have 6 entries"):
        LinearSoftmaxPolicy(2, 2).parameters = np.zeros(5)
    with pytest.raises(ValueError, match="unknown policy 'softmax'"):
        policy_class("softmax")


def test_user_features():
    policy = LinearSoftmaxPolicy(2, 2, features=lambda s: np.array([s[0] * s[1], 1.0]))
    assert policy.num_parameters == 4
    with pytest.raises(ValueError, match="cannot be saved"):
        policy.config()
