"""CartPoles: K CartPole envs stepped as arrays give, env by env, what env.step gives."""

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs.cartpoles import CartPoles, cartpoles_refusal


def test_every_step_equals_the_envs_own_step_through_episodes_and_time_limits():
    count, rng = 5, np.random.default_rng(3)
    batched = [gym.make("CartPole-v1", max_episode_steps=25) for _ in range(count)]
    alone = [gym.make("CartPole-v1", max_episode_steps=25) for _ in range(count)]
    poles = CartPoles(batched)
    for k in range(count):
        batched[k].reset(seed=k)
        alone[k].reset(seed=k)
        poles.started(k)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(1500):
        actions = rng.integers(0, 2, count)
        rows = np.flatnonzero(rng.random(count) < 0.8)  # some envs sit a step out
        observations, rewards, terminated, truncated = poles.step(actions[rows], rows)
        for j, k in enumerate(rows):
            expected = alone[k].step(int(actions[k]))
            assert observations[j].dtype == np.float32
            np.testing.assert_array_equal(observations[j], expected[0])
            assert (rewards[j], terminated[j], truncated[j]) == expected[1:4]
            if terminated[j] or truncated[j]:
                ends["terminated" if terminated[j] else "truncated"] += 1
                np.testing.assert_array_equal(batched[k].unwrapped.state,
                                              alone[k].unwrapped.state)  # fmt: skip
                assert batched[k].unwrapped.steps_beyond_terminated == \
                    alone[k].unwrapped.steps_beyond_terminated  # fmt: skip
                batched[k].reset()
                alone[k].reset()
                poles.started(k)
    assert ends["terminated"] > 20 and ends["truncated"] > 5
    poles.write_back()
    for k in range(count):
        np.testing.assert_array_equal(batched[k].unwrapped.state, alone[k].unwrapped.state)
        assert batched[k]._elapsed_steps == alone[k]._elapsed_steps
        assert batched[k].unwrapped.np_random.bit_generator.state == \
            alone[k].unwrapped.np_random.bit_generator.state  # fmt: skip
        # and each env steps on alone from there exactly as its twin
        np.testing.assert_array_equal(batched[k].step(1)[0], alone[k].step(1)[0])


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda: gym.make("MountainCar-v0"), "MountainCarEnv is not CartPoleEnv"),
        (lambda: gym.wrappers.TransformReward(gym.make("CartPole-v1"), lambda r: 2 * r),
         "wrapper TransformReward"),
        (lambda: gym.make("CartPole-v1", sutton_barto_reward=True), "non-default"),
        (lambda: gym.make("CartPole-v1", render_mode="rgb_array"), "render_mode='rgb_array'"),
    ],
)
def test_other_envs_are_refused_with_the_reason(make, reason):
    env = make()
    assert reason in cartpoles_refusal(env)
    with pytest.raises(ValueError, match="CartPoles cannot step env 0"):
        CartPoles([env])
    assert cartpoles_refusal(gym.make("CartPole-v1")) is None


def test_an_env_must_be_reset_before_it_is_read():
    with pytest.raises(ValueError, match="env 0 has not been reset"):
        CartPoles([gym.make("CartPole-v1")]).started(0)
