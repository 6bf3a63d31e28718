import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rlcore.envs import GridWorldEnv, HallwayEnv, RandomStartWrapper
from rlcore.tabular import QLearning


def test_starts_cover_the_non_terminal_states() -> None:
    env = RandomStartWrapper(HallwayEnv(6))
    env.reset(seed=0)
    starts = {env.reset()[0] for _ in range(200)}
    assert starts == set(range(6))
    assert env.unwrapped.state in starts


def test_seeded_resets_repeat() -> None:
    first = RandomStartWrapper(HallwayEnv())
    second = RandomStartWrapper(HallwayEnv())
    a = [first.reset(seed=3)[0]] + [first.reset()[0] for _ in range(20)]
    b = [second.reset(seed=3)[0]] + [second.reset()[0] for _ in range(20)]
    assert a == b


def test_toy_text_env_and_holes_excluded() -> None:
    env = RandomStartWrapper(gym.make("FrozenLake-v1"))
    env.reset(seed=1)
    starts = {env.reset()[0] for _ in range(300)}
    assert starts == {0, 1, 2, 3, 4, 6, 8, 9, 10, 13, 14}  # no holes, no goal
    state = env.reset()[0]
    assert env.unwrapped.s == state


def test_explicit_state_and_state_list() -> None:
    env = RandomStartWrapper(HallwayEnv(), states=[2, 3])
    assert {env.reset(seed=s)[0] for s in range(20)} == {2, 3}
    assert env.reset(options={"state": 0})[0] == 0
    with pytest.raises(ValueError, match="states must lie in"):
        RandomStartWrapper(HallwayEnv(), states=[9])


def test_refuses_envs_without_a_model() -> None:
    with pytest.raises(ValueError, match="RandomStartWrapper needs"):
        RandomStartWrapper(gym.make("CartPole-v1"))


def test_passes_gymnasium_checks_and_trains() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "differs from the unwrapped version"
        check_env(RandomStartWrapper(GridWorldEnv()), skip_render_check=True)
    env = RandomStartWrapper(HallwayEnv())
    agent = QLearning(env, learning_rate=1.0, gamma=0.9, epsilon=0.3).learn(2000)
    assert not agent.fast_path
    assert np.allclose(agent.q_values[:4, 1], [729.0, 810.0, 900.0, 1000.0])
