import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, mdp_from_gymnasium
from rlcore.evaluation import ExactReference
from rlcore.mdp import value_iteration
from rlcore.model_based import PrioritizedSweeping


def test_one_episode_sweeps_the_reward_back_to_s0() -> None:
    agent = PrioritizedSweeping(HallwayEnv(10), gamma=0.9, planning_steps=20, seed=0)
    for state in range(10):
        agent.update(state, 1, 1000.0 if state == 9 else 0.0, state + 1, state == 9)
    np.testing.assert_allclose(agent.q_values[:10, 1], 1000.0 * 0.9 ** np.arange(9, -1, -1))


def test_backups_are_bounded_by_planning_steps() -> None:
    agent = PrioritizedSweeping(HallwayEnv(10), gamma=0.9, planning_steps=2, seed=0)
    for state in range(9):
        agent.update(state, 1, 0.0, state + 1, False)
    result = agent.update(9, 1, 1000.0, 10, True)
    assert result["backups"] == 2.0
    assert agent.q_values[8, 1] == pytest.approx(900.0) and agent.q_values[7, 1] == 0.0


def test_full_backups_on_a_known_model_reach_q_star() -> None:
    # Fed every transition of the (deterministic) hallway often enough, the sweeps solve it.
    env = HallwayEnv()
    agent = PrioritizedSweeping(env, gamma=0.9, planning_steps=100, priority_threshold=1e-9)
    for _ in range(3):
        for state in range(4):
            for action in range(2):
                next_state = int(np.argmax(env.mdp.transitions[state, action]))
                reward = float(env.mdp.rewards[state, action])
                agent.update(state, action, reward, next_state, next_state == 4)
    np.testing.assert_allclose(agent.q_values[:4], value_iteration(env.mdp).q_values[:4], atol=1e-6)


def test_learns_frozen_lake() -> None:
    env = gym.make("FrozenLake-v1")
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    agent = PrioritizedSweeping(env, gamma=0.99, epsilon=0.2, planning_steps=10, seed=2)
    agent.learn(6000)
    assert reference.gap(agent.policy()) < 0.1
