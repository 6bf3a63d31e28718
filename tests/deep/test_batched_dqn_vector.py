"""BatchedDQN on vector envs: seed k with n sub-envs is DQN(vector env, seed=k), bit for bit."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

torch = pytest.importorskip("torch")

from rlcore.deep import DQN, BatchedDQN  # noqa: E402
from rlcore.deep.batched import vector_env  # noqa: E402
from rlcore.deep.batched_envs import VectorSeeds, greedy_actions  # noqa: E402

# 4 sub-envs: a vector step is 4 env steps; train_freq and target_update_interval count as
# SB3's (docs/deep.md, "Vectorized environments"); a buffer of 301 rows wraps mid-step.
SMALL = {
    "learning_starts": 60,
    "train_freq": 4,
    "gradient_steps": 2,
    "batch_size": 16,
    "target_update_interval": 32,
    "buffer_size": 301,
    "net_arch": (16, 16),
    "horizon": 1600,
}
N = 4

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class SameReward(gym.RewardWrapper):
    """A wrapper CartPoles does not take: the sub-envs are stepped by their vector env."""

    def reward(self, reward):
        return reward


def wrapped(mode):
    def make():
        return gym.vector.SyncVectorEnv(
            [lambda: SameReward(gym.make("CartPole-v1")) for _ in range(N)], autoreset_mode=mode
        )

    return make


def alone(seed, steps, make=lambda: vector_env("CartPole-v1", N), **settings):
    return DQN(make(), seed=seed, **{**SMALL, **settings}).learn(steps)


def assert_same_run(batched, single, assert_same_learner):
    assert batched.num_timesteps == single.num_timesteps
    assert batched.num_gradient_steps == single.num_gradient_steps > 0
    assert batched.episode_returns == single.episode_returns
    assert len(single.episode_returns) > 20  # episodes ended and sub-envs were reset
    # weights, target, Adam, replay rows, counters, generators, the learning curve
    assert_same_learner(batched, single)
    np.testing.assert_array_equal(batched.progress.observations, single.progress.observations)
    np.testing.assert_array_equal(batched.progress.episode_returns,
                                  single.progress.episode_returns)  # fmt: skip
    for mine, theirs in zip(batched.env.envs, single.env.envs, strict=True):
        np.testing.assert_array_equal(mine.unwrapped.state, theirs.unwrapped.state)
        assert mine.unwrapped.np_random.bit_generator.state == (
            theirs.unwrapped.np_random.bit_generator.state
        )


@pytest.mark.parametrize(
    "settings",
    [{}, {"double": True, "loss": "huber", "gradient_steps": -1, "max_grad_norm": 0.5}],
    ids=["defaults", "double-huber-all-steps"],
)
def test_each_seed_is_bit_identical_to_dqn_on_its_vector_env(settings, assert_same_learner):
    # 1,202 steps: 301 vector steps, past learning_starts, mid-episode at the end; the
    # last vector step runs 2 steps past the budget.
    batch = BatchedDQN("CartPole-v1", [3, 0, 11], num_envs=N, **{**SMALL, **settings})
    assert isinstance(batch.envs, VectorSeeds) and batch.envs.cartpoles is not None  # compiled
    batch.learn(1202)
    for learner in batch.learners:
        assert learner.num_envs == N and learner.progress.overshoot == 2
        assert_same_run(learner, alone(learner.seed, 1202, **settings), assert_same_learner)


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_other_vector_envs_step_one_by_one_and_stay_identical(mode, assert_same_learner):
    batch = BatchedDQN(wrapped(mode), [2, 7], **SMALL)
    assert isinstance(batch.envs, VectorSeeds) and batch.envs.cartpoles is None
    batch.learn(800)
    for learner in batch.learners:
        assert_same_run(learner, alone(learner.seed, 800, wrapped(mode)), assert_same_learner)


def test_learn_in_parts_equals_one_call(assert_same_learner):
    whole = BatchedDQN("CartPole-v1", [1, 2], num_envs=N, **SMALL).learn(1001)
    parts = BatchedDQN("CartPole-v1", [1, 2], num_envs=N, **SMALL)
    for steps in (301, 301, 399):  # each call ends past its budget; the next one counts it
        parts.learn(steps)
    assert parts.num_timesteps == whole.num_timesteps == 1004
    for a, b in zip(whole.learners, parts.learners, strict=True):
        assert_same_learner(a, b)


def test_a_batch_of_loaded_vector_learners_resumes_as_each_alone(tmp_path, assert_same_learner):
    batch = BatchedDQN("CartPole-v1", [5, 6], num_envs=N, **SMALL).learn(600)
    resumed = []
    for learner in batch.learners:
        path = tmp_path / f"seed{learner.seed}.safetensors"
        learner.save(path)
        one = DQN.load(path, env=vector_env("CartPole-v1", N)).learn(400)
        resumed.append((DQN.load(path, env=vector_env("CartPole-v1", N)), one))
    again = BatchedDQN.from_learners([loaded for loaded, _ in resumed]).learn(400)
    for learner, (_, one) in zip(again.learners, resumed, strict=True):
        assert_same_learner(learner, one)


def test_a_seeds_learner_goes_on_alone_as_an_ordinary_vector_dqn(assert_same_learner):
    learner = BatchedDQN("CartPole-v1", [4], num_envs=N, **SMALL).learn(400).learners[0]
    learner.learn(400)
    assert_same_run(learner, alone(4, 800), assert_same_learner)


def test_what_cannot_step_in_lockstep_is_refused():
    with pytest.raises(ValueError, match="autoreset mode NextStep"):
        BatchedDQN(lambda: gym.make_vec("CartPole-v1", num_envs=2), [0, 1], **SMALL)
    with pytest.raises(ValueError, match="num_envs=2 goes with an env id"):
        BatchedDQN(wrapped(AutoresetMode.SAME_STEP), [0], num_envs=2, **SMALL)
    with pytest.raises(ValueError, match="num_envs"):
        BatchedDQN("CartPole-v1", [0], num_envs=0, **SMALL)
    vector = DQN(vector_env("CartPole-v1", N), seed=0, **SMALL)
    single = DQN(gym.make("CartPole-v1"), seed=1, **SMALL)
    with pytest.raises(ValueError, match="learner 1 steps 1 env, learner 0 4 envs"):
        BatchedDQN.from_learners([vector, single])
    other = DQN(vector_env("CartPole-v1", 2), seed=1, **SMALL)
    with pytest.raises(ValueError, match="learner 1 steps 2 envs"):
        BatchedDQN.from_learners([vector, other])
    ahead = DQN(vector_env("CartPole-v1", N), seed=2, **SMALL).learn(8)
    with pytest.raises(ValueError, match="learner 1's num_timesteps"):
        BatchedDQN.from_learners([vector, ahead])


class NaNReward(gym.RewardWrapper):
    """NaN from the 5th step on."""

    steps = 0

    def reward(self, reward):
        self.steps += 1
        return float("nan") if self.steps >= 5 else reward


def test_a_non_finite_reward_is_refused_naming_the_seed_and_sub_env():
    def make():
        return gym.vector.SyncVectorEnv(
            [lambda: NaNReward(gym.make("CartPole-v1")) for _ in range(2)],
            autoreset_mode=AutoresetMode.SAME_STEP,
        )

    # the 5th vector step of 2 sub-envs, after 8 steps
    with pytest.raises(ValueError, match=r"reward nan of seed 8's sub-env 0 after step 8 "):
        BatchedDQN(make, [8], **SMALL).learn(20)


def test_greedy_actions_are_those_each_seed_takes_alone():
    # 4 seeds on vector envs of 6: greedy rows 0, 1, 2 and 6 of them (a stacked product per
    # count), against each DQN's own products (predict for one row, _greedy_actions for more)
    learners = [DQN(vector_env("CartPole-v1", 6), seed=k, net_arch=(33, 7)) for k in range(4)]
    layers = [
        (np.stack([lr._numpy_layers[i][0] for lr in learners]),
         np.stack([lr._numpy_layers[i][1][None, :] for lr in learners]))
        for i in range(3)
    ]  # fmt: skip
    observations = np.random.default_rng(0).normal(size=(4, 6, 4)).astype(np.float32)
    greedy = np.zeros((4, 6), bool)
    greedy[1, 3] = True
    greedy[2, [0, 5]] = True
    greedy[3] = True
    actions = greedy_actions(layers, observations, greedy)
    assert not actions[~greedy].any()
    assert actions[1, 3] == learners[1].predict(observations[1, 3])
    for k in (2, 3):
        rows = np.flatnonzero(greedy[k])
        alone = learners[k]._greedy_actions(observations[k, rows])
        np.testing.assert_array_equal(actions[k, rows], alone)
    two = np.zeros((4, 6), bool)  # every seed with two greedy rows: one stacked product
    two[:, [1, 4]] = True
    actions = greedy_actions(layers, observations, two)
    for k, learner in enumerate(learners):
        np.testing.assert_array_equal(actions[k, [1, 4]],
                                      learner._greedy_actions(observations[k, [1, 4]]))  # fmt: skip
