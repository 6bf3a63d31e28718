import gymnasium as gym
import numpy as np
import pytest
from policy_search_helpers import bandit_env, solve_cartpole

from rlcore.envs import ChainEnv
from rlcore.evaluation import evaluate
from rlcore.evaluation.metrics import ExactReference
from rlcore.policy_search import (
    FiniteDifference,
    FiniteDifferenceConfig,
    LinearSoftmaxPolicy,
    TabularSoftmaxPolicy,
    finite_difference_gradient,
    perturbations,
)


class ActionIsTheta:
    """A deterministic "policy" whose action is theta itself, so R(theta) is known exactly."""

    name = "action_is_theta"  # not registered

    def __init__(self, theta):
        self._theta = np.array(theta, dtype=np.float64)

    @property
    def parameters(self):
        return self._theta.copy()

    @parameters.setter
    def parameters(self, value):
        self._theta = np.array(value, dtype=np.float64)

    def sample(self, observation, rng):
        return self._theta.copy()

    def mode(self, observation):
        return self._theta.copy()

    def log_prob(self, observation, action):
        raise NotImplementedError

    def grad_log_prob(self, observation, action):
        raise NotImplementedError

    def score(self, observations, actions, weights):
        raise NotImplementedError

    def config(self):
        return {}


class OneStep(gym.Env):
    """One step: the action a in [-100, 100]^2 is paid reward(a), and the episode ends."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Box(-100.0, 100.0, (2,), np.float64)

    def __init__(self, reward):
        self.reward = reward

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        return 0, float(self.reward(action)), True, False, {}


def one_gradient(reward, theta, **settings):
    """theta after one ascent with the defaults (or ``settings``), and the learner."""
    learner = FiniteDifference(OneStep(reward), ActionIsTheta(theta), **settings)
    learner.learn(episodes=learner.episodes_per_gradient)
    assert learner.num_gradients == 1
    return learner.policy.parameters, learner


def test_the_defaults():
    config = FiniteDifferenceConfig()
    assert (config.step_size, config.perturbation, config.max_step) == (0.1, 0.5, 10.0)
    assert (config.episodes_per_estimate, config.central, config.gamma) == (2, False, 0.99)


def test_one_ascent_with_the_defaults_by_hand():
    # R(a) = 2 a0 - a1^2 at theta = (0, 1), epsilon = 0.5, eta = 0.1:
    # R(theta) = -1, R(theta + 0.5 e0) = 1 - 1 = 0, R(theta + 0.5 e1) = -1.5^2 = -2.25
    # g = ((0 + 1) / 0.5, (-2.25 + 1) / 0.5) = (2, -2.5); eta g = (0.2, -0.25), norm 0.32 < 10
    theta, learner = one_gradient(lambda a: 2 * a[0] - a[1] ** 2, [0.0, 1.0])
    np.testing.assert_allclose(learner.last_gradient, [2.0, -2.5], rtol=1e-12)
    np.testing.assert_allclose(theta, [0.2, 0.75], rtol=1e-12)
    assert learner.episode_returns == [-1.0] * 2 + [0.0] * 2 + [-2.25] * 2  # rows of m = 2


def test_a_step_longer_than_max_step_is_cut_to_it():
    # R(a) = 300 a0 + 400 a1 at 0: g = (150, 200) / 0.5 = (300, 400); eta g = (30, 40) has
    # norm 50 > 10, so the step is (30, 40) * 10 / 50 = (6, 8)
    theta, learner = one_gradient(lambda a: 300 * a[0] + 400 * a[1], [0.0, 0.0])
    np.testing.assert_allclose(learner.last_gradient, [300.0, 400.0], rtol=1e-12)
    np.testing.assert_allclose(theta, [6.0, 8.0], rtol=1e-12)
    theta, _ = one_gradient(lambda a: 300 * a[0] + 400 * a[1], [0.0, 0.0], max_step=None)
    np.testing.assert_allclose(theta, [30.0, 40.0], rtol=1e-12)


def test_a_policy_whose_perturbed_returns_all_equal_its_own_does_not_move():
    # R(a) = min(a0, 1) at theta = (2, 0): R(theta) = R(theta + 0.5 e0) = R(theta + 0.5 e1) = 1,
    # so g = 0 exactly and theta stays: the step vanishes where the returns level off
    theta, learner = one_gradient(lambda a: min(a[0], 1.0), [2.0, 0.0])
    assert learner.last_gradient.tolist() == [0.0, 0.0]
    assert theta.tolist() == [2.0, 0.0]


#: A linear softmax theta that balances CartPole-v1 for 500 steps, also 0.5 off in each
#: parameter (seed 2's after 200,000 steps with the defaults, rounded to two decimals).
SOLVED_THETA = [0.56, 1.32, -0.97, 4.12, -6.0, 7.84, -9.66, 11.7, 3.91, 4.88]


def test_a_solved_cartpole_policy_stays_solved():
    # every episode of every row runs to the 500-step time limit, so under common random
    # numbers all rows' discounted returns are equal bit for bit: g = 0, theta does not move
    env = gym.make("CartPole-v1")
    policy = LinearSoftmaxPolicy.for_env(env)
    policy.parameters = SOLVED_THETA
    learner = FiniteDifference(env, policy, seed=1)
    learner.learn(episodes=2 * learner.episodes_per_gradient)
    assert learner.num_gradients == 2
    assert set(learner.episode_lengths) == {500}
    assert learner.last_gradient.tolist() == [0.0] * 10
    assert learner.policy.parameters.tolist() == SOLVED_THETA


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


@pytest.mark.slow
def test_the_final_policy_after_100_000_steps_is_solved_on_4_of_5_seeds():
    # the target, measured as a user would: learn(100_000), then 20 greedy episodes
    finals = []
    for seed in range(5):
        learner = FiniteDifference(gym.make("CartPole-v1"), seed=seed).learn(100_000)
        result = evaluate(learner, gym.make("CartPole-v1"), episodes=20, seed=20_000)
        finals.append(result.mean_return)
    assert sum(final >= 475 for final in finals) >= 4, finals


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


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "10"])
def test_max_step_must_be_positive_and_finite_or_none(bad):
    with pytest.raises(ValueError, match=rf"max_step must be a number > 0; got {bad!r}"):
        FiniteDifferenceConfig(max_step=bad)
    assert FiniteDifferenceConfig(max_step=None).max_step is None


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
