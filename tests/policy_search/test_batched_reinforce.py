"""BatchedReinforce: K seeds in one process (on one env or vector envs), each bit-identical to
the seed run alone."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

pytest.importorskip("torch")

from rlcore.envs import make_registered_vector
from rlcore.policy_search import BatchedReinforce, Reinforce
from rlcore.policy_search.batched_vector import _Stepper


def cartpole():
    return gym.make("CartPole-v1")


def assert_same_learning(first, second):
    """Policy, optimizer, learning curve, counters and the action generator."""
    np.testing.assert_array_equal(first.policy.parameters, second.policy.parameters)
    assert first.episode_returns == second.episode_returns
    assert first.episode_lengths == second.episode_lengths
    assert (first.num_timesteps, first.progress.overshoot, first.num_updates) == \
        (second.num_timesteps, second.progress.overshoot, second.num_updates)  # fmt: skip
    assert first.action_rng.bit_generator.state == second.action_rng.bit_generator.state
    first_arrays, first_state = first.optimizer.state()
    second_arrays, second_state = second.optimizer.state()
    assert first_state == second_state
    for name in first_arrays:
        np.testing.assert_array_equal(first_arrays[name], second_arrays[name])


def assert_same(first, second):
    assert_same_learning(first, second)
    assert first.env.unwrapped.np_random.bit_generator.state == \
        second.env.unwrapped.np_random.bit_generator.state  # fmt: skip
    np.testing.assert_array_equal(first.env.unwrapped.state, second.env.unwrapped.state)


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


# -- seeds on vector envs ---------------------------------------------------------------
def assert_same_vector(first, second):
    """As alone, and the sub-envs and the loop's episodes in progress too."""
    assert_same_learning(first, second)
    np.testing.assert_array_equal(first.progress.observations, second.progress.observations)
    np.testing.assert_array_equal(first.progress.resetting, second.progress.resetting)
    assert [len(t[0]) for t in first._trajectories] == [len(t[0]) for t in second._trajectories]
    for a, b in zip(first.env.envs, second.env.envs, strict=True):
        np.testing.assert_array_equal(a.unwrapped.state, b.unwrapped.state)
        assert a.unwrapped.np_random.bit_generator.state == \
            b.unwrapped.np_random.bit_generator.state  # fmt: skip
        assert a._elapsed_steps == b._elapsed_steps


SEEDS = [0, 1, 2]


@pytest.mark.parametrize("num_envs", [1, 3])
def test_each_seed_on_its_vector_env_is_its_run_alone(num_envs):
    batch = BatchedReinforce("CartPole-v1", SEEDS, num_envs=num_envs)
    assert batch.vector and _Stepper(batch.learners).cartpoles is not None  # compiled
    batch.learn(1500)
    for learner in batch.learners:
        alone = Reinforce(make_registered_vector("CartPole-v1", num_envs), seed=learner.seed)
        alone.learn(1500)
        assert_same_vector(learner, alone)
        assert learner.num_timesteps >= 1500 and learner.num_envs == num_envs


def test_learning_in_parts_and_callbacks_match_the_run_alone():
    calls = []

    def record(learner):
        calls.append((learner.seed, learner.num_timesteps, len(learner.episode_returns)))

    record.every = 400  # CallbackPoints: at the first episode end after each 400 steps
    batch = BatchedReinforce("CartPole-v1", SEEDS, num_envs=2)
    batch.learn(700, callback=record)
    batch.learn(900, callback=record)
    batched_calls = sorted(calls)
    calls.clear()
    for learner in batch.learners:
        alone = Reinforce(make_registered_vector("CartPole-v1", 2), seed=learner.seed)
        alone.learn(700, callback=record)
        alone.learn(900, callback=record)
        assert_same_vector(learner, alone)
    assert batched_calls == sorted(calls) and len(calls) > 2 * len(SEEDS)


def test_a_callback_that_stops_one_seed_stops_only_that_seed():
    def stop_seed_1(learner):
        return not (learner.seed == 1 and learner.num_timesteps > 0)

    batch = BatchedReinforce("CartPole-v1", SEEDS, num_envs=2)
    batch.learn(600, callback=stop_seed_1)
    for learner in batch.learners:
        alone = Reinforce(make_registered_vector("CartPole-v1", 2), seed=learner.seed)
        alone.learn(600, callback=stop_seed_1)
        assert_same_vector(learner, alone)
    steps = {learner.seed: learner.num_timesteps for learner in batch.learners}
    assert steps[1] < 600 <= steps[0] and steps[2] >= 600


def next_step_vector():
    return gym.make_vec("CartPole-v1", 2, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.NEXT_STEP})  # fmt: skip


def test_other_vector_envs_step_one_by_one_and_match_too():
    learners = [Reinforce(next_step_vector(), seed=seed) for seed in SEEDS]
    batch = BatchedReinforce.from_learners(learners)
    assert _Stepper(batch.learners).cartpoles is None  # NEXT_STEP: gymnasium steps them
    batch.learn(800)
    for learner in batch.learners:
        alone = Reinforce(next_step_vector(), seed=learner.seed).learn(800)
        assert_same_vector(learner, alone)


def test_a_loaded_vector_seed_batches_again_and_goes_on_as_alone(tmp_path):
    first = Reinforce(make_registered_vector("CartPole-v1", 2), seed=4).learn(500)
    first.save(tmp_path / "seed.safetensors")
    loaded = Reinforce.load(tmp_path / "seed.safetensors",
                            env=make_registered_vector("CartPole-v1", 2))  # fmt: skip
    BatchedReinforce.from_learners([loaded]).learn(600)
    again = Reinforce.load(tmp_path / "seed.safetensors",
                           env=make_registered_vector("CartPole-v1", 2)).learn(600)  # fmt: skip
    assert_same_vector(loaded, again)


def test_mixed_and_misnamed_batches_are_refused():
    single = Reinforce(gym.make("CartPole-v1"), seed=0)
    vector = Reinforce(make_registered_vector("CartPole-v1", 2), seed=1)
    other = Reinforce(make_registered_vector("CartPole-v1", 3), seed=2)
    with pytest.raises(ValueError, match="all from vector envs of as many sub-envs"):
        BatchedReinforce.from_learners([single, vector])
    with pytest.raises(ValueError, match="all from vector envs of as many sub-envs"):
        BatchedReinforce.from_learners([vector, other])
    with pytest.raises(ValueError, match="num_envs must be"):
        BatchedReinforce("CartPole-v1", [0], num_envs=0)
    with pytest.raises(ValueError, match="num_envs=2 goes with an env id"):
        BatchedReinforce(lambda: gym.make("CartPole-v1"), [0], num_envs=2)
