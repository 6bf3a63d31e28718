import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, mdp_from_gymnasium
from rlcore.evaluation import ExactDiagnostics, ExactReference, model_of
from rlcore.evaluation.diagnostics import GAP, METRICS, STEPS, VALUE_ERROR
from rlcore.tabular import QLearning


def test_records_every_k_steps_under_fixed_names() -> None:
    env = gym.make("FrozenLake-v1")
    diagnostics = ExactDiagnostics(env, every=250, epsilon=0.05)
    agent = QLearning(env, seed=0).learn(1000, callback=diagnostics)
    history = diagnostics.arrays()
    assert set(history) == set(METRICS)
    assert history[STEPS].tolist() == [0, 250, 500, 750, 1000]
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    assert history[GAP][-1] == pytest.approx(reference.gap(agent.policy()))
    assert history[VALUE_ERROR][-1] == pytest.approx(reference.value_error(agent.q_values))
    assert history["rollout/episodes"][-1] == len(agent.episode_returns)
    assert history["rollout/cumulative_return"][-1] == pytest.approx(sum(agent.episode_returns))


def test_first_epsilon_optimal_step_on_the_hallway() -> None:
    diagnostics = ExactDiagnostics(HallwayEnv(), every=10, epsilon=1e-9)
    agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9, epsilon=0.5, seed=0)
    agent.learn(300, callback=diagnostics)
    first = diagnostics.first_epsilon_optimal_step  # exact: between two records
    assert first is not None
    steps, gaps = diagnostics.history[STEPS], diagnostics.history[GAP]
    index = steps.index(-(-first // 10) * 10)  # the first record at or after it
    assert gaps[index] <= 1e-9 < gaps[index - 1]


def test_compares_at_the_learners_gamma() -> None:
    env = HallwayEnv()  # env.mdp.gamma = 0.9
    diagnostics = ExactDiagnostics(env, every=100)
    agent = QLearning(env, gamma=0.5)
    diagnostics(agent)
    assert diagnostics.reference(agent).mdp.gamma == 0.5
    assert ExactDiagnostics(env, gamma=0.7).reference(agent).mdp.gamma == 0.7


def test_learner_agnostic_policy_only() -> None:
    class Fixed:
        num_timesteps = 5
        gamma = 0.9

        def policy(self) -> np.ndarray:
            return np.array([0, 1, 1, 1, 0])

    diagnostics = ExactDiagnostics(HallwayEnv())
    diagnostics(Fixed())
    assert diagnostics.history[GAP] == [pytest.approx(728.0)]
    assert np.isnan(diagnostics.history[VALUE_ERROR][0])
    with pytest.raises(TypeError, match="neither a q_values"):
        diagnostics(object())


def test_model_of_and_bad_arguments() -> None:
    assert model_of(HallwayEnv()).num_states == 5
    assert model_of(gym.make("Taxi-v4")).num_states == 500
    with pytest.raises(ValueError, match="every must be a positive integer"):
        ExactDiagnostics(HallwayEnv(), every=0)
