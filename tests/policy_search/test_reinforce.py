import gymnasium as gym
import numpy as np
import pytest
from policy_search_helpers import bandit_env

from rlcore.envs import ChainEnv
from rlcore.evaluation.metrics import ExactReference
from rlcore.policy_search import (
    LinearGaussianPolicy,
    Reinforce,
    TabularSoftmaxPolicy,
    discounted_returns,
)
from rlcore.protocols import Learner


def test_discounted_reward_to_go_by_hand():
    np.testing.assert_allclose(discounted_returns([1.0, 0.0, 2.0], 0.9), [1 + 0.81 * 2, 1.8, 2.0])


def test_gradient_on_a_one_step_bandit_matches_the_exact_gradient():
    rewards = np.array([1.0, 0.0, 2.0])
    policy = TabularSoftmaxPolicy(2, 3)
    theta = np.zeros(6)
    theta[:3] = [0.2, -0.3, 0.1]
    policy.parameters = theta
    probabilities = policy.table()[0]
    exact = probabilities * (rewards - probabilities @ rewards)  # d/dtheta sum_a P(a) r(a)
    episodes = 8_000
    learner = Reinforce(
        bandit_env(rewards), policy, learning_rate=1e-9, baseline=False,
        normalize_returns=False, optimizer="sgd", episodes_per_update=episodes, gamma=1.0,
    )
    learner.learn(episodes=episodes)
    assert learner.num_updates == 1
    # per-episode terms r(a) (onehot(a) - P) have standard deviation <= 2: 4 sigma / sqrt(n)
    np.testing.assert_allclose(learner.last_gradient[:3], exact, atol=8 / np.sqrt(episodes))
    np.testing.assert_allclose(learner.last_gradient[3:], 0.0)


@pytest.mark.parametrize("baseline", [True, "learned"])
def test_learns_a_tabular_chain_scored_exactly(baseline):
    env = ChainEnv(6)
    reference = ExactReference(env.mdp)
    learner = Reinforce(env, "tabular_softmax", learning_rate=0.1, gamma=0.9, baseline=baseline)
    assert reference.gap(learner.policy.table()) > 0.4
    learner.learn(episodes=200)
    assert reference.gap(learner.policy.table()) < 0.05


def test_improves_on_cartpole_with_a_small_budget():
    learner = Reinforce(gym.make("CartPole-v1"), "linear_softmax", learning_rate=0.05, seed=0)
    learner.learn(10_000)
    returns = learner.episode_returns
    assert np.mean(returns[-20:]) > 2 * np.mean(returns[:20])


def test_gaussian_policy_on_pendulum_runs_and_clips_actions():
    env = gym.make("Pendulum-v1", max_episode_steps=20)
    learner = Reinforce(env, "auto", learning_rate=0.01, episodes_per_update=2)
    assert isinstance(learner.policy, LinearGaussianPolicy)
    learner.learn(episodes=4)
    assert learner.num_updates == 2 and learner.num_timesteps == 80
    action = learner.predict(np.array([1.0, 0.0, 100.0]))
    assert env.action_space.contains(action)


def test_follows_the_learner_protocol():
    learner = Reinforce(ChainEnv(4), "tabular_softmax")
    assert isinstance(learner, Learner)
    assert learner.update(0, 1, 0.0, 1, False) == {}
    metrics = learner.update(1, 1, 1.0, 2, True)
    assert metrics["rollout/episode_return"] == 1.0 and "train/gradient_norm" in metrics
    assert learner.episode_lengths == [2]


def test_same_seed_same_result_and_other_seeds_differ():
    def run(seed):
        learner = Reinforce(gym.make("CartPole-v1"), "linear_softmax", seed=seed)
        learner.learn(episodes=30)
        return learner.policy.parameters, learner.episode_returns

    first, second, other = run(3), run(3), run(4)
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1] == second[1]
    assert first[1] != other[1]


@pytest.mark.parametrize("baseline", [True, "learned", False])
def test_resume_mid_batch_equals_an_uninterrupted_run(tmp_path, baseline):
    def make():
        return Reinforce(gym.make("CartPole-v1"), "linear_softmax", baseline=baseline,
                         episodes_per_update=3, seed=5)

    unbroken = make().learn(episodes=20)
    make().learn(episodes=10).save(tmp_path / "reinforce.safetensors")  # 1 episode in a batch
    resumed = Reinforce.load(tmp_path / "reinforce.safetensors").learn(episodes=10)
    np.testing.assert_array_equal(resumed.policy.parameters, unbroken.policy.parameters)
    assert resumed.episode_returns == unbroken.episode_returns
    assert resumed.num_updates == unbroken.num_updates


def test_load_checks_the_learner_and_env(tmp_path):
    env = ChainEnv(4)
    Reinforce(env, "tabular_softmax").learn(episodes=2).save(tmp_path / "r.safetensors")
    with pytest.raises(ValueError, match="env that has no registered id; pass env="):
        Reinforce.load(tmp_path / "r.safetensors")
    loaded = Reinforce.load(tmp_path / "r.safetensors", env=env)
    assert loaded.episode_lengths and loaded.policy_name == "tabular_softmax"
    from rlcore.policy_search import FiniteDifference

    with pytest.raises(ValueError, match="holds a Reinforce, not a FiniteDifference"):
        FiniteDifference.load(tmp_path / "r.safetensors", env=env)


def test_bad_input_raises_naming_the_value():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="learning_rate must be a number > 0; got -1"):
        Reinforce(env, "linear_softmax", learning_rate=-1)
    with pytest.raises(ValueError, match=r"baseline must be one of .* got 'median'"):
        Reinforce(env, "linear_softmax", baseline="median")
    with pytest.raises(ValueError, match="optimizer must be one of"):
        Reinforce(env, "linear_softmax", optimizer="rmsprop")
    with pytest.raises(ValueError, match=r"Discrete action space.*Box"):
        Reinforce(gym.make("Pendulum-v1"), "tabular_softmax")
    with pytest.raises(ValueError, match="policy must be a policy object"):
        Reinforce(env, 3)
    with pytest.raises(ValueError, match="learn needs total_steps"):
        Reinforce(env, "linear_softmax").learn()
