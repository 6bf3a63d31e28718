import gymnasium as gym
import numpy as np
import pytest
from policy_search_helpers import bandit_env, solve_cartpole

from rlcore.envs import ChainEnv
from rlcore.evaluation.metrics import ExactReference
from rlcore.policy_search import (
    FiniteDifference,
    FiniteDifferenceConfig,
    TabularSoftmaxPolicy,
    finite_difference_gradient,
    perturbations,
)


def smooth_return(theta):
    return float(np.sin(theta[0]) * np.exp(0.5 * theta[1]) - theta[2] ** 2 + theta[0] * theta[2])


def smooth_gradient(theta):
    return np.array([
        np.cos(theta[0]) * np.exp(0.5 * theta[1]) + theta[2],
        0.5 * np.sin(theta[0]) * np.exp(0.5 * theta[1]),
        -2 * theta[2] + theta[0],
    ])


@pytest.mark.parametrize("central, order", [(False, 1), (True, 2)])
def test_estimator_matches_the_analytic_gradient_of_a_smooth_return(central, order):
    theta = np.array([0.3, -0.4, 0.7])
    errors = []
    for epsilon in (1e-2, 1e-3):
        estimate = finite_difference_gradient(smooth_return, theta, epsilon, central)
        errors.append(np.max(np.abs(estimate - smooth_gradient(theta))))
    assert errors[1] < 1e-2 ** order * 2
    # forward differences are first-order accurate, central second-order
    assert errors[0] / errors[1] == pytest.approx(10.0**order, rel=0.3)


def test_learner_gradient_on_a_bandit_matches_the_exact_gradient():
    rewards = np.array([1.0, 0.0, 2.0])
    theta = np.zeros(6)
    theta[:3] = [0.2, -0.3, 0.1]

    def exact_return(parameters):  # R(theta) = sum_a P(a) r(a), known in closed form
        preferences = np.exp(parameters[:3])
        return float(preferences @ rewards / preferences.sum())

    probabilities = np.exp(theta[:3]) / np.exp(theta[:3]).sum()
    analytic = probabilities * (rewards - probabilities @ rewards)
    expected = finite_difference_gradient(exact_return, theta, 0.5, central=True)
    np.testing.assert_allclose(expected[:3], analytic, atol=0.02)  # the bias at epsilon 0.5

    policy = TabularSoftmaxPolicy(2, 3)
    policy.parameters = theta
    learner = FiniteDifference(
        bandit_env(rewards), policy, perturbation=0.5, episodes_per_estimate=1000, central=True,
        gamma=1.0,
    )
    learner.learn(episodes=learner.episodes_per_gradient)
    assert learner.num_gradients == 1
    np.testing.assert_allclose(learner.last_gradient, expected, atol=0.06)  # ~3 standard errors
    np.testing.assert_allclose(learner.last_gradient[:3], analytic, atol=0.08)


def test_episodes_per_gradient():
    env = gym.make("CartPole-v1")
    assert FiniteDifference(env, episodes_per_estimate=3).episodes_per_gradient == 11 * 3
    assert FiniteDifference(env, episodes_per_estimate=3, central=True).episodes_per_gradient == 60
    assert perturbations(2, 0.5, central=True).tolist() == [
        [0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]
    ]


def test_common_random_numbers_give_zero_differences_at_equal_parameters():
    env = gym.make("CartPole-v1")
    learner = FiniteDifference(env, perturbation=1e-12, episodes_per_estimate=2)
    learner.learn(episodes=learner.episodes_per_gradient)
    np.testing.assert_allclose(learner.last_gradient, 0.0)  # identical episodes


def test_learns_a_tabular_chain_scored_exactly():
    env = ChainEnv(6)
    reference = ExactReference(env.mdp)
    learner = FiniteDifference(env, "tabular_softmax", step_size=1.0, gamma=0.9, seed=0)
    start = reference.gap(learner.policy.table())
    learner.learn(episodes=500)
    assert reference.gap(learner.policy.table()) < 0.5 * start


def test_improves_on_cartpole_with_a_small_budget():
    learner = FiniteDifference(gym.make("CartPole-v1"), "linear_softmax", seed=3)
    learner.learn(15_000)
    returns = learner.episode_returns
    assert np.mean(returns[-50:]) > 2 * np.mean(returns[:50])


@pytest.mark.slow
def test_solves_cartpole_with_its_defaults():
    learner = FiniteDifference(gym.make("CartPole-v1"), "linear_softmax", seed=0)
    assert solve_cartpole(learner) is not None


def test_same_seed_same_result_and_other_seeds_differ():
    def run(seed):
        learner = FiniteDifference(gym.make("CartPole-v1"), seed=seed).learn(episodes=60)
        return learner.policy.parameters, learner.episode_returns

    first, second, other = run(1), run(1), run(2)
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1] == second[1]
    assert not np.array_equal(first[0], other[0])


def test_resume_equals_an_uninterrupted_run(tmp_path):
    env = gym.make("CartPole-v1")
    unbroken = FiniteDifference(env, seed=4).learn(episodes=57)
    first = FiniteDifference(gym.make("CartPole-v1"), seed=4).learn(episodes=30)  # mid-estimate
    first.save(tmp_path / "fd.safetensors")
    resumed = FiniteDifference.load(tmp_path / "fd.safetensors").learn(episodes=27)
    np.testing.assert_array_equal(resumed.policy.parameters, unbroken.policy.parameters)
    assert resumed.episode_returns == unbroken.episode_returns
    assert resumed.num_timesteps == unbroken.num_timesteps
    assert resumed.num_gradients == unbroken.num_gradients


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), float("inf")])
def test_perturbation_must_be_positive_and_finite(bad):
    with pytest.raises(ValueError, match=rf"perturbation must be a number > 0; got {bad!r}"):
        FiniteDifference(gym.make("CartPole-v1"), perturbation=bad)


def test_other_bad_input_raises():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="episodes_per_estimate must be an integer >= 1; got 0"):
        FiniteDifference(env, episodes_per_estimate=0)
    with pytest.raises(ValueError, match=r"gamma must be a number in \[0, 1\]; got 1.5"):
        FiniteDifference(env, gamma=1.5)
    with pytest.raises(ValueError, match="FiniteDifference has no setting 'learning_rate'"):
        FiniteDifference(env, learning_rate=0.1)
    with pytest.raises(ValueError, match="policy must be one of 'auto', 'tabular_softmax'"):
        FiniteDifference(env, config=FiniteDifferenceConfig(policy="softmax"))
    with pytest.raises(ValueError, match=r"Discrete action space.*Box"):
        FiniteDifference(gym.make("Pendulum-v1"), "linear_softmax")
