"""Section 13.2.8: the hallway with alpha = 1 and gamma = 0.9."""

import pytest

from rlcore.envs import HallwayEnv
from rlcore.tabular import QLearning, run_batched

RIGHT = 1


def trip_right(agent: QLearning, length: int, goal: float = 1000.0) -> None:
    for state in range(length):
        end = state == length - 1
        agent.update(state, RIGHT, goal if end else 0.0, state + 1, end)


def test_four_trips_before_s0_prefers_right() -> None:
    agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9)
    agent.update(0, 0, 1.0, 4, True)  # one look left: Q(s0, left) = 1
    seen = []
    for _ in range(4):
        trip_right(agent, 4)
        seen.append(float(agent.q_values[0, RIGHT]))
    assert seen == [0.0, 0.0, 0.0, 729.0]
    assert agent.predict(0) == RIGHT
    assert agent.q_values[:4, RIGHT].tolist() == [729.0, 810.0, 900.0, 1000.0]


@pytest.mark.parametrize("length", [1, 2, 3, 4, 6, 8])
def test_trips_needed_grow_with_the_length(length: int) -> None:
    agent = QLearning(HallwayEnv(length), learning_rate=1.0, gamma=0.9)
    agent.update(0, 0, 1.0, length, True)
    trips = 0
    while agent.q_values[0, RIGHT] <= agent.q_values[0, 0]:
        trip_right(agent, length)
        trips += 1
    assert trips == length


def test_epsilon_greedy_with_step_cost_finds_the_goal_rarely() -> None:
    # With step reward -1, a zero table prefers left; the goal needs n rare right moves.
    env = HallwayEnv(3, step_reward=-1.0)
    result = run_batched(env, seeds=64, total_steps=3000, learning_rate=1.0, gamma=0.9,
                         epsilon=0.5, eval_every=1, epsilon_optimal=1e-9)
    episodes = result.first_epsilon_optimal_episode
    assert (episodes > 0).all()
    # (epsilon / 2) ** n = 1 / 64 per episode to reach the goal: tens of episodes
    assert 5 < float(episodes.mean()) < 500
