import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv
from rlcore.evaluation import EvaluationResult, evaluate
from rlcore.tabular import Linear, QLearning


class Constant:
    def __init__(self, action: int) -> None:
        self.action = action

    def predict(self, state: int) -> int:
        return self.action


def test_deterministic_returns() -> None:
    result = evaluate(Constant(0), HallwayEnv(), episodes=5, seed=0)
    assert isinstance(result, EvaluationResult)
    assert result.returns.tolist() == [1.0] * 5 and result.mean_length == 1.0
    assert result.std_return == 0.0


def test_reproducible_and_cut_at_the_limit() -> None:
    agent = QLearning(gym.make("FrozenLake-v1"), learning_rate=Linear(0.1, 0.005, 50_000),
                      epsilon=0.5).learn(50_000)
    first = evaluate(agent, gym.make("FrozenLake-v1"), episodes=200, seed=3)
    second = evaluate(agent, gym.make("FrozenLake-v1"), episodes=200, seed=3)
    assert np.array_equal(first.returns, second.returns)
    assert 0.6 < first.mean_return <= 0.9  # V*(s0) with gamma = 1 is about 0.82 (undiscounted)
    looping = evaluate(Constant(1), HallwayEnv(step_reward=0.0), episodes=1, seed=0,
                       max_episode_steps=3)
    assert looping.truncated.tolist() == [True] and looping.lengths.tolist() == [3]


def test_bad_episodes() -> None:
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        evaluate(Constant(0), HallwayEnv(), episodes=0, seed=0)
