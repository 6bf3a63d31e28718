import gymnasium as gym

from rlcore.experiments.policy_search_comparison import (
    DiscretizedCartPole,
    cartpole_rows,
    concept_49_tables,
    dimension_rows,
    tabular_rows,
)


def test_discretized_cartpole_is_a_discrete_env():
    env = DiscretizedCartPole(gym.make("CartPole-v1"))
    observation, _ = env.reset(seed=0)
    assert env.observation_space.n == 324 and env.observation_space.contains(observation)


def test_small_versions_of_the_concept_49_tables():
    rows = tabular_rows(seeds=[0], max_episodes=50)
    assert [row[:2] for row in rows[:3]] == [
        ["chain, 6 states", "finite differences"],
        ["chain, 6 states", "REINFORCE"],
        ["chain, 6 states", "Q-learning"],
    ]
    assert rows[1][2] == "1/1"  # REINFORCE finds the chain's optimal greedy policy
    dimension = dimension_rows(sizes=(4,), seeds=[0], max_episodes=400)
    assert [row[:3] for row in dimension] == [[4, 8, "finite differences"], [4, 8, "REINFORCE"]]
    assert dimension[0][3] == "1/1"
    cartpole = cartpole_rows(seeds=[0], budget=5_000, every=5_000)
    assert [row[0] for row in cartpole] == [
        "finite differences, linear softmax", "REINFORCE, linear softmax", "Q-learning, 324 bins"
    ]


def test_tables_render_as_markdown():
    text = concept_49_tables(quick=True, cartpole=False)
    assert text.count("| chain states |") == 1 and "| problem" in text
