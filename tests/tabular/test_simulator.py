import gymnasium as gym
import pytest

from rlcore.tabular.simulator import direct_step


def test_direct_step_counts_the_time_limit_like_the_wrapper():
    wrapped = gym.make("Taxi-v4", max_episode_steps=3)
    direct = gym.make("Taxi-v4", max_episode_steps=3)
    wrapped.reset(seed=5)
    direct.reset(seed=5)
    step = direct_step(direct)
    assert step is not None
    for _ in range(2):  # two episodes: the counter restarts with each reset
        for _ in range(3):
            assert step(1)[:4] == wrapped.step(1)[:4]
        assert direct._elapsed_steps == 3
        wrapped.reset()
        direct.reset()


def test_direct_step_refuses_wrappers_that_may_change_a_step():
    env = gym.wrappers.TransformReward(gym.make("FrozenLake-v1"), lambda reward: 2 * reward)
    assert direct_step(env) is None
    assert direct_step(gym.make("FrozenLake-v1", disable_env_checker=True)) is not None


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_direct_step_without_a_time_limit_is_the_inner_step(env_id):
    env = gym.make(env_id).env  # OrderEnforcing(PassiveEnvChecker(...)), no time limit
    step = direct_step(env)
    assert step is not None and step.__self__ is env.unwrapped
