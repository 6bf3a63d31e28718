"""BatchedDQN: K seeds in one process, each bit-identical to the same seed run alone."""

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rlcore.deep import DQN, BatchedDQN  # noqa: E402
from rlcore.deep.batched import batch_refusal  # noqa: E402
from rlcore.deep.config import DQNConfig  # noqa: E402
from rlcore.envs import ChainEnv  # noqa: E402

SMALL = {
    "learning_starts": 60,
    "train_freq": 16,
    "gradient_steps": 4,
    "batch_size": 16,
    "target_update_interval": 32,
    "buffer_size": 300,
    "net_arch": (16, 16),
    "horizon": 600,
}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def cartpole():
    return gym.make("CartPole-v1")


def single(seed, steps, **settings):
    return DQN(cartpole(), seed=seed, **{**SMALL, **settings}).learn(steps)


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"double": True, "loss": "huber", "tau": 0.5},
        {"max_grad_norm": None, "learning_rate_final": None, "gradient_steps": -1},
        # weights of 15 x 4 and 7 x 15 floats (kept as K tensors), a batch of 12 (1/12 rounds)
        {"net_arch": (15, 7), "batch_size": 12, "max_grad_norm": 0.5},
    ],
    ids=["defaults", "double-huber-soft", "no-clip-constant-lr", "odd-sizes-tight-clip"],
)
def test_each_seed_is_bit_identical_to_the_seed_run_alone(settings, assert_same_learner):
    # 450 steps: past learning_starts, 24 training rounds, mid-episode at the end.
    batch = BatchedDQN(cartpole, [3, 0, 11], **{**SMALL, **settings}).learn(450)
    for learner in batch.learners:
        alone = single(learner.seed, 450, **settings)
        assert learner.num_gradient_steps == alone.num_gradient_steps > 0
        assert learner.episode_returns == alone.episode_returns
        # weights, target, Adam, replay rows, generators, the env's episode in progress
        assert_same_learner(learner, alone)
        np.testing.assert_array_equal(learner.env.unwrapped.state, alone.env.unwrapped.state)


def test_learn_in_parts_equals_one_call_and_matches_q_values():
    whole = BatchedDQN(cartpole, [1, 2], **SMALL).learn(400)
    parts = BatchedDQN(cartpole, [1, 2], **SMALL)
    for _ in range(4):
        parts.learn(100)
    observations = np.array([[0.01, -0.2, 0.03, 0.1], [0.0, 0.5, -0.05, -0.3]], np.float32)
    np.testing.assert_array_equal(whole.q_values(observations), parts.q_values(observations))
    for k, learner in enumerate(whole.learners):
        np.testing.assert_array_equal(whole.q_values(observations)[k],
                                      learner.q_values(observations[k]))  # fmt: skip
    assert whole.num_timesteps == parts.num_timesteps == 400


def test_a_batch_of_loaded_learners_resumes_exactly(tmp_path, assert_same_learner):
    batch = BatchedDQN(cartpole, [5, 6], **SMALL).learn(250)  # mid-episode, Adam has state
    paths = []
    for learner in batch.learners:
        paths.append(tmp_path / f"seed{learner.seed}.safetensors")
        learner.save(paths[-1])
    resumed = BatchedDQN.from_learners([DQN.load(p, env=cartpole()) for p in paths]).learn(200)
    for learner in resumed.learners:
        assert_same_learner(learner, single(learner.seed, 450))


def test_a_seeds_learner_trains_on_alone_as_an_ordinary_dqn(assert_same_learner):
    learner = BatchedDQN(cartpole, [4], **SMALL).learn(200).learners[0]
    learner.learn(150)
    assert_same_learner(learner, single(4, 350))


def test_callback_sees_up_to_date_learners_and_can_stop():
    seen = []

    class Every:
        every = 100

        def __call__(self, batch):
            seen.append([learner.num_timesteps for learner in batch.learners])
            return batch.num_timesteps < 200

    batch = BatchedDQN(cartpole, [0, 1], **SMALL).learn(500, callback=Every())
    assert seen == [[0, 0], [100, 100], [200, 200]]
    assert batch.num_timesteps == 200


def test_a_registered_id_makes_one_env_per_seed():
    batch = BatchedDQN("CartPole-v1", [0, 1], **SMALL)
    first, second = (learner.env for learner in batch.learners)
    assert first is not second and first.spec.id == "CartPole-v1"


@pytest.mark.parametrize(
    ("make", "settings", "message"),
    [
        (cartpole, {"architecture": "per_action"}, "architecture 'per_action'"),
        (lambda: ChainEnv(4), {}, r"observation space Discrete\(4\)"),
    ],
)
def test_what_it_cannot_batch_is_refused_with_the_reason(make, settings, message):
    with pytest.raises(ValueError, match=message):
        BatchedDQN(make, [0, 1], **{**SMALL, **settings})


def test_batch_refusal_is_none_for_the_shared_layout_on_box_observations():
    env = cartpole()
    assert batch_refusal(DQNConfig(), env.observation_space, env.action_space) is None


def test_learners_that_cannot_step_together_are_refused():
    with pytest.raises(ValueError, match="at least one learner"):
        BatchedDQN.from_learners([])
    a = DQN(cartpole(), seed=0, **SMALL)
    b = DQN(cartpole(), seed=1, **{**SMALL, "batch_size": 8})
    with pytest.raises(ValueError, match="learner 1's config"):
        BatchedDQN.from_learners([a, b])
    shared = DQN(a.env, seed=1, **SMALL)
    with pytest.raises(ValueError, match="its own env"):
        BatchedDQN.from_learners([a, shared])
    ahead = DQN(cartpole(), seed=2, **SMALL).learn(10)
    with pytest.raises(ValueError, match="learner 1's num_timesteps"):
        BatchedDQN.from_learners([a, ahead])
    with pytest.raises(ValueError, match="make_env must be"):
        BatchedDQN(3, [0])
    vector = DQN(gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync"), **SMALL)
    with pytest.raises(ValueError, match=r"autoreset mode NextStep.*SAME_STEP"):
        BatchedDQN.from_learners([vector])
    with pytest.raises(ValueError, match="total_steps"):
        BatchedDQN(cartpole, [0], **SMALL).learn(-1)


class NaNReward(gym.Wrapper):
    """NaN from the 5th step on."""

    steps = 0

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return observation, float("nan") if self.steps >= 5 else reward, terminated, truncated, info


def test_a_non_finite_reward_is_refused_naming_the_seed_and_step():
    batch = BatchedDQN(lambda: NaNReward(cartpole()), [8], **SMALL)
    with pytest.raises(ValueError, match=r"reward nan of seed 8 at step 5 "):
        batch.learn(10)


def test_a_diverging_seed_is_named():
    batch = BatchedDQN(cartpole, [0, 9], **{**SMALL, "learning_rate": 1e30, "max_grad_norm": None})
    with pytest.raises(FloatingPointError, match=r"non-finite .* in seed \d"):
        batch.learn(600)
