"""DQN on a Gymnasium VectorEnv: autoresets, SB3's step meanings, seeding, curves, files."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from rlcore.deep import DQN  # noqa: E402
from rlcore.envs import ChainEnv  # noqa: E402
from rlcore.evaluation.metrics import ExactReference  # noqa: E402
from rlcore.saving import FileFormatError  # noqa: E402
from rlcore.seeding import env_seed  # noqa: E402

MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


class ScriptedEnv(gym.Env):
    """Episodes of scripted lengths and endings; each observation names its step.

    The observation of step t of episode k of sub-env i is 1000 i + 100 k + t, so every
    stored transition says where it came from. Episode k lasts ``lengths[k % len]`` steps
    and ends terminated where ``ends[k % len]`` is "term", truncated where it is "trunc";
    the reward of step t is t + 1. Every reset's ``seed`` is recorded in ``seeds``.
    """

    observation_space = gym.spaces.Box(0.0, 1e6, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, index, lengths, ends):
        self.index, self.lengths, self.ends = index, lengths, ends
        self.episode, self.t, self.seeds = -1, 0, []

    def _observation(self):
        return np.array([1000 * self.index + 100 * self.episode + self.t], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        self.episode, self.t = self.episode + 1, 0
        return self._observation(), {}

    def step(self, action):
        self.t += 1
        k = self.episode % len(self.lengths)
        over = self.t == self.lengths[k]
        terminated, truncated = over and self.ends[k] == "term", over and self.ends[k] == "trunc"
        return self._observation(), float(self.t), terminated, truncated, {}


SCRIPTS = [([2, 3], ["term", "trunc"]), ([4], ["trunc"]), ([1, 2], ["trunc", "term"])]


def scripted(mode, scripts=SCRIPTS):
    return SyncVectorEnv(
        [lambda i=i, s=s: ScriptedEnv(i, *s) for i, s in enumerate(scripts)], autoreset_mode=mode
    )


def expected_transitions(index, lengths, ends, episodes):
    """Sub-env ``index``'s transitions (s, r, s', terminated) over ``episodes`` episodes."""
    rows = []
    for k in range(episodes):
        length, end = lengths[k % len(lengths)], ends[k % len(ends)]
        for t in range(length):
            code = 1000 * index + 100 * k
            rows.append((code + t, t + 1.0, code + t + 1, end == "term" and t + 1 == length))
    return rows


NO_TRAINING = {"learning_starts": 10_000, "buffer_size": 1000, "net_arch": (4,)}


@pytest.mark.parametrize("mode", MODES)
def test_the_replay_holds_each_sub_envs_transitions_and_no_reset_step(mode):
    agent = DQN(scripted(mode), seed=0, **NO_TRAINING).learn(60)
    storage, size = agent.replay_buffer.storage, len(agent.replay_buffer)
    assert size == agent.num_timesteps >= 60
    rows = list(zip(storage["observations"][:size, 0].astype(int).tolist(),
                    storage["rewards"][:size].tolist(),
                    storage["next_observations"][:size, 0].astype(int).tolist(),
                    storage["terminated"][:size].astype(bool).tolist(), strict=True))
    for index, (lengths, ends) in enumerate(SCRIPTS):
        mine = [row for row in rows if row[0] // 1000 == index]
        assert mine == expected_transitions(index, lengths, ends, 40)[: len(mine)]
        assert len(mine) >= 10  # every sub-env moved on
    # every step is in the curve's finished episodes or in an episode in progress
    assert sum(agent.episode_lengths) + int(agent.progress.episode_lengths.sum()) == size


@pytest.mark.parametrize("mode", MODES)
def test_the_learning_curve_lists_episodes_in_the_order_they_end(mode):
    # sub-env 0: episodes of 2 steps; sub-env 1: of 3 steps (all truncated).
    env = scripted(mode, [([2], ["trunc"]), ([3], ["trunc"])])
    agent = DQN(env, seed=0, **NO_TRAINING).learn(episodes=4)
    if mode == AutoresetMode.NEXT_STEP:
        # vector steps: 1 2 | 3 (0 resets) 4 5 | ...; sub-env 0 ends at 2, 5; sub-env 1 at 3, 7
        assert agent.episode_lengths == [2, 3, 2, 3]
    else:  # the reset is in the same step: 0 ends at 2, 4, 6; 1 at 3, 6
        assert agent.episode_lengths == [2, 3, 2, 2, 3]
    assert agent.episode_returns == [{2: 3.0, 3: 6.0}[n] for n in agent.episode_lengths]


def test_the_first_reset_is_seeded_by_the_one_rule_and_later_ones_continue():
    env = scripted(AutoresetMode.NEXT_STEP)
    DQN(env, seed=5, **NO_TRAINING).learn(40)
    for index, sub_env in enumerate(env.envs):
        seeds = sub_env.unwrapped.seeds
        assert seeds[0] == env_seed(5) + index  # Gymnasium: sub-env i gets seed + i
        assert len(seeds) > 2 and all(seed is None for seed in seeds[1:])


def test_a_vector_env_must_say_its_autoreset_mode():
    env = scripted(AutoresetMode.NEXT_STEP)
    env.metadata = {k: v for k, v in env.metadata.items() if k != "autoreset_mode"}
    with pytest.raises(ValueError, match="autoreset mode"):
        DQN(env, **NO_TRAINING)
    env.metadata["autoreset_mode"] = "sometimes"
    with pytest.raises(ValueError, match="'sometimes'"):
        DQN(env, **NO_TRAINING)


SMALL = {
    "learning_starts": 100,
    "train_freq": 4,
    "gradient_steps": 2,
    "batch_size": 16,
    "target_update_interval": 20,
    "buffer_size": 2000,
    "net_arch": (16,),
    "horizon": 1500,
}


@pytest.mark.parametrize("mode", MODES)
def test_one_sub_env_is_the_single_env_dqn_bit_for_bit(mode, deterministic_torch):
    """With n = 1 every counter, draw and gradient step is the single env's."""
    single = DQN(gym.make("CartPole-v1"), seed=3, **SMALL).learn(700)
    vector = gym.make_vec("CartPole-v1", num_envs=1, vectorization_mode="sync",
                          vector_kwargs={"autoreset_mode": mode})
    agent = DQN(vector, seed=3, **SMALL).learn(700)
    assert agent.num_timesteps == single.num_timesteps == 700
    assert agent.num_gradient_steps == single.num_gradient_steps > 0
    assert agent.episode_returns == single.episode_returns
    for a, b in zip(agent.q_network.parameters(), single.q_network.parameters(), strict=True):
        assert torch.equal(a, b)
    np.testing.assert_array_equal(agent.replay_buffer.storage["next_observations"],
                                  single.replay_buffer.storage["next_observations"])


def counting(agent):
    """Count the target updates and training rounds of ``agent`` (wraps its two methods)."""
    counts = {"target": 0, "rounds": []}
    update_target, train = agent._update_target, agent._train

    def counted_target():
        counts["target"] += 1
        update_target()

    def counted_train(steps):
        counts["rounds"].append((agent.num_timesteps, steps))
        return train(steps)

    agent._update_target, agent._train = counted_target, counted_train
    return counts


def test_intervals_count_as_stable_baselines3_counts_them():
    """n = 4: target every 10 // 4 = 2 vector steps; a round every 3 vector steps (12 env
    steps) once num_timesteps > 30; gradient_steps=-1 trains on the round's 12 steps."""
    env = scripted(AutoresetMode.SAME_STEP, [([50], ["trunc"])] * 4)
    agent = DQN(env, seed=0, learning_starts=30, train_freq=3, gradient_steps=-1,
                target_update_interval=10, batch_size=4, net_arch=(4,), tau=0.5)
    counts = counting(agent)
    agent.learn(40)  # 10 vector steps of 4
    assert agent.num_timesteps == 40 and agent.num_vector_steps == 10
    assert counts["target"] == 5  # vector steps 2, 4, 6, 8, 10
    assert counts["rounds"] == [(36, 12)]  # vector steps 3 (12), 6 (24) <= 30; 9 (36) trains
    assert agent.num_gradient_steps == 12


def test_a_budget_that_is_no_multiple_of_n_ends_at_the_next_vector_step_and_carries_over():
    env = scripted(AutoresetMode.SAME_STEP, [([50], ["trunc"])] * 4)
    agent = DQN(env, seed=0, **NO_TRAINING)
    assert agent.learn(10).num_timesteps == 12  # 3 vector steps; 2 past the budget
    assert agent.progress.overshoot == 2
    assert agent.learn(10).num_timesteps == 20  # the 2 count toward this call's 10
    assert agent.learn(0).num_timesteps == 20


def test_callbacks_fire_once_per_vector_step_that_crosses_points():
    env = scripted(AutoresetMode.SAME_STEP, [([3], ["term"])] * 4)
    calls = []

    def callback(learner):
        calls.append((learner.num_timesteps, len(learner.episode_returns)))

    callback.every = 2  # a vector step of 4 crosses two points: one call
    DQN(env, seed=0, **NO_TRAINING).learn(12, callback=callback)
    assert calls == [(0, 0), (4, 0), (8, 0), (12, 4)]
    calls.clear()
    callback.every, callback.every_episodes = None, 3
    DQN(env, seed=0, **NO_TRAINING).learn(24, callback=callback)
    assert calls == [(0, 0), (12, 4), (24, 8)]  # episodes 3 and 6 lie in vector steps 3, 6


def cartpole(n, mode="sync"):
    return gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode=mode)


def test_same_seed_same_result_and_learning_in_pieces_equals_at_once(
    deterministic_torch, assert_same_learner
):
    whole = DQN(cartpole(3), seed=1, **SMALL).learn(1000)
    again = DQN(cartpole(3), seed=1, **SMALL).learn(1000)
    pieces = DQN(cartpole(3), seed=1, **SMALL).learn(301).learn(400).learn(299)
    # the first vector step at or past 1000 (autoreset steps move fewer than 3 sub-envs)
    assert 1000 <= whole.num_timesteps < 1003
    assert_same_learner(whole, again)
    assert_same_learner(whole, pieces)
    other = DQN(cartpole(3), seed=2, **SMALL).learn(1000)
    assert other.episode_returns != whole.episode_returns


def test_the_numpy_vectorized_cartpole_works_too():
    agent = DQN(cartpole(4, "vector_entry_point"), seed=0, **SMALL).learn(800)
    assert 800 <= agent.num_timesteps < 804 and agent.num_gradient_steps > 0
    assert sum(agent.episode_lengths) + int(agent.progress.episode_lengths.sum()) == (
        agent.num_timesteps
    )


def test_a_vector_dqn_saves_and_loads_all_but_the_episodes_in_progress(
    tmp_path, deterministic_torch, assert_same_learner
):
    agent = DQN(cartpole(3), seed=1, **SMALL).learn(601)
    path = tmp_path / "agent.safetensors"
    agent.save(path)
    loaded = DQN.load(path, env=cartpole(3))
    assert loaded.num_timesteps == agent.num_timesteps
    assert loaded.num_vector_steps == agent.num_vector_steps
    assert loaded.progress.overshoot == agent.num_timesteps - 601
    assert loaded.episode_returns == agent.episode_returns
    assert_same_learner(agent, loaded)  # weights, Adam, replay, counters, generators, curve
    # it goes on from new episodes (seeded from the seed and the step count): reproducibly
    again = DQN.load(path, env=cartpole(3))
    assert_same_learner(loaded.learn(300), again.learn(300))
    assert 901 <= loaded.num_timesteps < 904  # the overshoot counted toward the 300


def test_loading_refuses_what_cannot_be_resumed(tmp_path):
    path = tmp_path / "agent.safetensors"
    DQN(cartpole(3), seed=1, **SMALL).learn(30).save(path)
    with pytest.raises(FileFormatError, match="vector env of 3 sub-envs; pass env="):
        DQN.load(path)
    with pytest.raises(FileFormatError, match="vector env of 3 sub-envs; pass env="):
        DQN.load(path, env=gym.make("CartPole-v1"))
    with pytest.raises(FileFormatError, match="the given one has 2"):
        DQN.load(path, env=cartpole(2))
    single = tmp_path / "single.safetensors"
    DQN(gym.make("CartPole-v1"), seed=1, **SMALL).learn(30).save(single)
    with pytest.raises(FileFormatError, match="saved with a single env"):
        DQN.load(single, env=cartpole(3))


def test_update_of_one_transition_is_refused_on_a_vector_env():
    agent = DQN(cartpole(2), **NO_TRAINING)
    with pytest.raises(ValueError, match="update_batch"):
        agent.update(np.zeros(4), 0, 1.0, np.zeros(4), False)


def test_a_vector_dqn_solves_a_small_chain_with_discrete_observations():
    env = SyncVectorEnv([lambda: ChainEnv(6, gamma=0.9)] * 4)
    settings = {"gamma": 0.9, "net_arch": (32,), "learning_rate": 3e-3, "learning_starts": 200,
                "train_freq": 1, "gradient_steps": 2, "learning_rate_final": None,
                "batch_size": 32, "target_update_interval": 100, "exploration_fraction": 0.5,
                "horizon": 2000}
    agent = DQN(env, seed=0, **settings).learn(2000)
    reference = ExactReference(ChainEnv(6, gamma=0.9).mdp)
    assert reference.gap([agent.predict(s) for s in range(6)]) < 1e-6


@pytest.mark.slow
def test_dqn_defaults_with_four_cartpoles_solve_it():
    """With train_freq divided by n, as many gradient steps per env step as with one env."""
    from rlcore.evaluation import evaluate

    agent = DQN(cartpole(4), seed=0, train_freq=16).learn(50_000)
    assert evaluate(agent, gym.make("CartPole-v1"), episodes=20, seed=123).mean_return >= 475


def test_the_schedules_say_what_is_due_by_hand():
    from rlcore.deep.config import DQNConfig, step_schedule, vector_schedule

    config = DQNConfig(target_update_interval=100, train_freq=4, gradient_steps=-1,
                       learning_starts=40)  # fmt: skip
    assert step_schedule(config, 100) == (True, 4)  # a round of train_freq steps
    assert step_schedule(config, 40) == (False, None)  # not past learning_starts
    assert step_schedule(config, 41) == (False, None)
    # 8 sub-envs: the target every 100 // 8 = 12 vector steps, a round every 4
    assert vector_schedule(config, 8, 12, 96, 64) == (True, 32, 96)  # the 32 steps since 64
    assert vector_schedule(config, 8, 5, 40, 32) == (False, None, 32)
    assert vector_schedule(config, 8, 4, 32, 0) == (False, None, 32)  # a round, too early
    fixed = DQNConfig(train_freq=4, gradient_steps=2)
    assert vector_schedule(fixed, 8, 8, 1064, 1032) == (True, 2, 1064)  # 64 // 8 = 8
