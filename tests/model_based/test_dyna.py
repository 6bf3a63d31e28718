from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, mdp_from_gymnasium
from rlcore.evaluation import ExactReference
from rlcore.model_based import DynaQ, PrioritizedSweeping
from rlcore.tabular import QLearning, q_learning_update

RIGHT = 1


def _feed_right_episode(learner, length: int) -> None:
    """One episode of experience: right from every state of the hallway to the +1000."""
    for state in range(length):
        last = state == length - 1
        learner.update(state, RIGHT, 1000.0 if last else 0.0, state + 1, last)


def _episodes_until_s0_prefers_right(learner, length: int, limit: int = 50) -> int:
    for episode in range(1, limit + 1):
        _feed_right_episode(learner, length)
        if learner.q_values[0, RIGHT] > 0.0:
            return episode
    return limit + 1


@pytest.mark.parametrize("length", [4, 10])
def test_dyna_propagates_the_hallway_reward_in_fewer_episodes_than_q_learning(length: int) -> None:
    # The same experience for both: one-step Q-learning moves the reward back one state per
    # episode (section 13.2.8), so s0 learns of it only in episode `length`.
    q_learning = QLearning(HallwayEnv(length), learning_rate=1.0, gamma=0.9, seed=0)
    dyna = DynaQ(HallwayEnv(length), learning_rate=1.0, gamma=0.9, planning_steps=30, seed=0)
    assert _episodes_until_s0_prefers_right(q_learning, length) == length
    assert _episodes_until_s0_prefers_right(dyna, length) <= 2


def test_dyna_with_no_planning_is_q_learning() -> None:
    dyna = DynaQ(HallwayEnv(), learning_rate=0.5, gamma=0.9, planning_steps=0, seed=0)
    q_values = np.zeros((5, 2))
    steps = [(0, 0.0, 1, False), (1, 0.0, 2, False), (2, 0.0, 3, False), (3, 1000.0, 4, True)]
    for state, reward, next_state, terminated in steps + steps:
        action = RIGHT
        expected = q_learning_update(
            q_values, state, action, reward, next_state, terminated, 0.5, 0.9
        )
        result = dyna.update(state, action, reward, next_state, terminated)
        assert result["td_error"] == expected
    np.testing.assert_array_equal(dyna.q_values, q_values)


def test_dyna_learns_frozen_lake() -> None:
    env = gym.make("FrozenLake-v1")
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    agent = DynaQ(env, learning_rate=0.1, gamma=0.99, epsilon=0.2, planning_steps=10, seed=1)
    agent.learn(6000)
    assert reference.gap(agent.policy()) < 0.2  # the uniform policy's gap is about 0.53


@pytest.mark.parametrize("cls", [DynaQ, PrioritizedSweeping])
def test_same_seed_same_run_and_different_seeds_differ(cls) -> None:
    def run(seed: int):
        return cls(gym.make("FrozenLake-v1"), gamma=0.99, epsilon=0.3, seed=seed).learn(1500)

    first, again, other = run(5), run(5), run(6)
    np.testing.assert_array_equal(first.q_values, again.q_values)
    assert first.episode_returns == again.episode_returns
    assert first.episode_lengths != other.episode_lengths


@pytest.mark.parametrize("cls", [DynaQ, PrioritizedSweeping])
@pytest.mark.parametrize("env_name", ["frozen_lake", "hallway"])
def test_save_load_resume_equals_uninterrupted(
    tmp_path: Path, resume_in_fresh_process, make_env, assert_same_checkpoint, cls, env_name: str
) -> None:
    settings = {"gamma": 0.95, "epsilon": 0.4, "planning_steps": 5, "seed": 2}
    whole = cls(make_env(env_name), **settings).learn(900)
    whole.save(tmp_path / "whole.safetensors")
    half = cls(make_env(env_name), **settings).learn(433)
    half.save(tmp_path / "half.safetensors")
    resumed = resume_in_fresh_process(cls.__name__, env_name, tmp_path / "half.safetensors", 467)
    assert_same_checkpoint(tmp_path / "whole.safetensors", resumed)


@pytest.mark.parametrize(
    ("cls", "settings", "message"),
    [
        (DynaQ, {"learning_rate": 1.5}, "learning_rate must stay in"),
        (DynaQ, {"planning_steps": -1}, "planning_steps must be an integer >= 0; got -1"),
        (DynaQ, {"q_init": float("nan")}, "q_init"),
        (DynaQ, {"gamma": -0.1}, r"gamma must be a number in \[0, 1\]; got -0.1"),
        (DynaQ, {"priority_threshold": 0.1}, "DynaQ has no setting 'priority_threshold'"),
        (PrioritizedSweeping, {"priority_threshold": 0.0}, "priority_threshold must be a number >"),
        (PrioritizedSweeping, {"planning_steps": 1.5}, "planning_steps must be an integer"),
        (PrioritizedSweeping, {"epsilon": -0.2}, "epsilon must stay in"),
    ],
)
def test_bad_settings_raise_naming_the_value(cls, settings: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        cls(HallwayEnv(), **settings)


@pytest.mark.parametrize("cls", [DynaQ, PrioritizedSweeping])
def test_bad_steps_raise(cls) -> None:
    learner = cls(HallwayEnv())
    with pytest.raises(ValueError, match=r"next_state 7 is outside the observation space"):
        learner.update(0, 1, 0.0, 7, False)
    with pytest.raises(ValueError, match=r"state 'a' is not an integer state of Discrete\(5\)"):
        learner.act("a")
