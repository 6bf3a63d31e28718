import gymnasium as gym
import pytest

from rlcore.tabular.simulator import direct_stepper


def test_direct_stepper_counts_the_time_limit_like_the_wrapper():
    wrapped = gym.make("Taxi-v4", max_episode_steps=3)
    direct = gym.make("Taxi-v4", max_episode_steps=3)
    wrapped.reset(seed=5)
    stepper = direct_stepper(direct)
    assert stepper is not None and stepper.max_episode_steps == 3
    assert stepper.reset(seed=5) == int(wrapped.unwrapped.s)
    for _ in range(2):  # two episodes: the count restarts with each reset
        for _ in range(3):
            assert stepper.step(1)[:4] == wrapped.step(1)[:4]
        assert stepper.elapsed == 3
        assert stepper.reset() == wrapped.reset()[0]


def test_direct_stepper_resumes_its_count_mid_episode():
    wrapped = gym.make("Taxi-v4", max_episode_steps=4)
    direct = gym.make("Taxi-v4", max_episode_steps=4)
    wrapped.reset(seed=1)
    direct.reset(seed=1)
    for _ in range(2):
        wrapped.step(0)
        direct.step(0)
    stepper = direct_stepper(direct, elapsed=2)
    assert stepper is not None
    assert [stepper.step(0)[3] for _ in range(2)] == [wrapped.step(0)[3] for _ in range(2)]
    assert stepper.elapsed == 4


def test_direct_stepper_refuses_wrappers_that_may_change_a_step():
    env = gym.wrappers.TransformReward(gym.make("FrozenLake-v1"), lambda reward: 2 * reward)
    assert direct_stepper(env) is None
    assert direct_stepper(gym.make("FrozenLake-v1", disable_env_checker=True)) is not None


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_direct_stepper_without_a_time_limit_is_the_inner_step(env_id):
    env = gym.make(env_id).env  # OrderEnforcing(PassiveEnvChecker(...)), no time limit
    stepper = direct_stepper(env)
    assert stepper is not None and stepper.max_episode_steps is None
    assert stepper.step.__self__ is env.unwrapped
