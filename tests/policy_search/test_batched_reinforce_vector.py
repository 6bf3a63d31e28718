"""BatchedReinforce of seeds on vector envs: each seed bit-identical to its run alone."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

pytest.importorskip("torch")

from rlcore.envs import make_registered_vector
from rlcore.policy_search import BatchedReinforce, Reinforce
from rlcore.policy_search.batched_vector import _Stepper


def assert_same_vector(first, second):
    """Policy, optimizer, learning curve, counters, generators, sub-envs and loop state."""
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
    with pytest.raises(ValueError, match="num_envs goes with an env id"):
        BatchedReinforce(lambda: gym.make("CartPole-v1"), [0], num_envs=2)
