"""BatchedReinforce: K seeds in one process, each bit-identical to the seed run alone."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")

from rlcore.policy_search import BatchedReinforce, Reinforce


def cartpole():
    return gym.make("CartPole-v1")


def assert_same(first, second):
    np.testing.assert_array_equal(first.policy.parameters, second.policy.parameters)
    assert first.episode_returns == second.episode_returns
    assert first.episode_lengths == second.episode_lengths
    assert (first.num_timesteps, first.progress.overshoot, first.num_updates) == \
        (second.num_timesteps, second.progress.overshoot, second.num_updates)  # fmt: skip
    assert first.action_rng.bit_generator.state == second.action_rng.bit_generator.state
    assert first.env.unwrapped.np_random.bit_generator.state == \
        second.env.unwrapped.np_random.bit_generator.state  # fmt: skip
    np.testing.assert_array_equal(first.env.unwrapped.state, second.env.unwrapped.state)
    first_arrays, first_state = first.optimizer.state()
    second_arrays, second_state = second.optimizer.state()
    assert first_state == second_state
    for name in first_arrays:
        np.testing.assert_array_equal(first_arrays[name], second_arrays[name])


@pytest.mark.parametrize(
    "settings",
    [{}, {"baseline": "learned", "episodes_per_update": 3, "optimizer": "sgd"}],
    ids=["defaults", "learned-baseline-batches-sgd"],
)
def test_each_seed_is_bit_identical_to_the_seed_run_alone(settings):
    batch = BatchedReinforce(cartpole, [2, 0, 7], **settings).learn(1500)
    for learner in batch.learners:
        alone = Reinforce(cartpole(), seed=learner.seed, **settings).learn(1500)
        assert_same(learner, alone)


def test_envs_other_than_cartpole_step_one_by_one_and_still_match():
    def pendulum_like():
        return gym.make("Acrobot-v1", max_episode_steps=40)

    batch = BatchedReinforce(pendulum_like, [0, 1]).learn(300)
    assert batch.cartpoles is None
    for learner in batch.learners:
        alone = Reinforce(pendulum_like(), seed=learner.seed).learn(300)
        np.testing.assert_array_equal(learner.policy.parameters, alone.policy.parameters)
        assert learner.episode_returns == alone.episode_returns


def test_learn_in_parts_and_loaded_learners_resume_exactly(tmp_path):
    batch = BatchedReinforce(cartpole, [3, 4]).learn(700)
    paths = []
    for learner in batch.learners:
        paths.append(tmp_path / f"seed{learner.seed}.safetensors")
        learner.save(paths[-1])
    resumed = BatchedReinforce.from_learners([Reinforce.load(p, env=cartpole()) for p in paths])
    resumed.learn(800)
    batch.learn(800)
    for learner, again in zip(batch.learners, resumed.learners, strict=True):
        alone = Reinforce(cartpole(), seed=learner.seed).learn(1500)
        np.testing.assert_array_equal(learner.policy.parameters, alone.policy.parameters)
        assert learner.episode_returns == alone.episode_returns == again.episode_returns
        np.testing.assert_array_equal(again.policy.parameters, alone.policy.parameters)


def test_callbacks_are_called_per_seed_where_reinforce_calls_them():
    class Every:
        every = 200

        def __init__(self):
            self.calls = []

        def __call__(self, learner):
            self.calls.append((learner.seed, learner.num_timesteps))
            return learner.num_timesteps < 400

    batched, alone = Every(), Every()
    BatchedReinforce(cartpole, [5, 6]).learn(2000, callback=batched)
    for seed in (5, 6):
        Reinforce(cartpole(), seed=seed).learn(2000, callback=alone)
    assert sorted(batched.calls) == sorted(alone.calls)
    assert any(steps >= 400 for _, steps in batched.calls)


def test_what_it_cannot_batch_is_refused():
    with pytest.raises(ValueError, match="at least one learner"):
        BatchedReinforce.from_learners([])
    with pytest.raises(ValueError, match=r"policy LinearSoftmaxPolicy \(only the MLP softmax"):
        BatchedReinforce(cartpole, [0], policy="linear_softmax")
    shared = Reinforce(cartpole(), seed=0)
    with pytest.raises(ValueError, match="its own env"):
        BatchedReinforce.from_learners([shared, Reinforce(shared.env, seed=1)])
    with pytest.raises(ValueError, match="make_env must be"):
        BatchedReinforce(None, [0])
    with pytest.raises(ValueError, match="total_steps"):
        BatchedReinforce(cartpole, [0]).learn(-5)
