import pytest

torch = pytest.importorskip("torch")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from policy_search_helpers import solve_cartpole  # noqa: E402

from rlcore.policy_search import MLPSoftmaxPolicy, Reinforce  # noqa: E402

torch.set_num_threads(1)


def test_lazy_name_and_registry():
    import rlcore.policy_search as policy_search

    assert policy_search.MLPSoftmaxPolicy is MLPSoftmaxPolicy
    learner = Reinforce(gym.make("CartPole-v1"))
    assert isinstance(learner.policy, MLPSoftmaxPolicy)


def test_gradient_matches_finite_differences_and_numpy_matches_torch():
    policy = MLPSoftmaxPolicy(3, 2, hidden_sizes=(4,), output_scale=1.0, seed=1)
    observation, action = np.array([0.3, -1.2, 0.5]), 1
    theta = policy.parameters
    numerical = np.zeros_like(theta)
    for i in range(theta.size):
        for sign in (1.0, -1.0):
            shifted = theta.copy()
            shifted[i] += sign * 1e-6
            policy.parameters = shifted
            numerical[i] += sign * policy.log_prob(observation, action) / 2e-6
    policy.parameters = theta
    np.testing.assert_allclose(policy.grad_log_prob(observation, action), numerical, atol=1e-7)
    torch_probabilities = torch.softmax(policy._torch_logits(observation), -1).detach().numpy()
    np.testing.assert_allclose(policy.probabilities(observation), torch_probabilities[0])


def test_for_env_refuses_box_actions():
    with pytest.raises(ValueError, match=r"Discrete action space.*Box"):
        MLPSoftmaxPolicy.for_env(gym.make("Pendulum-v1"))


def test_resume_equals_an_uninterrupted_run(tmp_path):
    unbroken = Reinforce(gym.make("CartPole-v1"), "mlp_softmax", seed=2).learn(episodes=12)
    first = Reinforce(gym.make("CartPole-v1"), "mlp_softmax", seed=2).learn(episodes=5)
    first.save(tmp_path / "mlp.safetensors")
    resumed = Reinforce.load(tmp_path / "mlp.safetensors").learn(episodes=7)
    np.testing.assert_array_equal(resumed.policy.parameters, unbroken.policy.parameters)
    assert resumed.episode_returns == unbroken.episode_returns


def test_improves_on_cartpole_with_a_small_budget():
    learner = Reinforce(gym.make("CartPole-v1"), "mlp_softmax", seed=0).learn(5_000)
    assert np.mean(learner.episode_returns[-10:]) > 2 * np.mean(learner.episode_returns[:10])


@pytest.mark.slow
def test_solves_cartpole_with_its_defaults():
    assert solve_cartpole(Reinforce(gym.make("CartPole-v1"), seed=0)) is not None
