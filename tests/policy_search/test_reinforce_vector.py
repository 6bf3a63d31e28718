"""REINFORCE on a Gymnasium VectorEnv: parallel episodes, steps over all sub-envs, files."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from rlcore.policy_search import FiniteDifference, LinearSoftmaxPolicy, Reinforce
from rlcore.policy_search.reinforce import batch_probabilities
from rlcore.saving import FileFormatError, load_file
from rlcore.seeding import env_seed, make_rng

MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


class ScriptedEnv(gym.Env):
    """Episodes of scripted lengths; the observation of step t of episode k of sub-env i is
    (1000 i + 100 k + t, 1); the reward of step t is t + 1; resets' seeds are recorded."""

    observation_space = gym.spaces.Box(0.0, 1e6, (2,), np.float64)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, index, lengths):
        self.index, self.lengths = index, lengths
        self.episode, self.t, self.seeds = -1, 0, []

    def _observation(self):
        return np.array([1000 * self.index + 100 * self.episode + self.t, 1.0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        self.episode, self.t = self.episode + 1, 0
        return self._observation(), {}

    def step(self, action):
        self.t += 1
        over = self.t == self.lengths[self.episode % len(self.lengths)]
        return self._observation(), float(self.t), over and self.episode % 2 == 0, over, {}


def scripted(mode, scripts=([2, 3], [4], [1, 2])):
    return SyncVectorEnv(
        [lambda i=i, s=s: ScriptedEnv(i, s) for i, s in enumerate(scripts)], autoreset_mode=mode
    )


def linear(env):
    return LinearSoftmaxPolicy(observation_size=2, num_actions=2)


@pytest.mark.parametrize("mode", MODES)
def test_each_sub_envs_episode_is_its_own_trajectory(mode):
    agent = Reinforce(scripted(mode), linear(None), seed=0, episodes_per_update=100)
    agent.learn(40)
    assert agent.num_updates == 0 and len(agent.batch) == len(agent.episode_returns)
    seen = {0: 0, 1: 0, 2: 0}
    for episode in agent.batch:
        codes = [int(observation[0]) for observation in episode.observations]
        index, k = codes[0] // 1000, codes[0] % 1000 // 100
        assert k == seen[index]  # each sub-env's episodes in order, none skipped
        seen[index] += 1
        length = ([2, 3], [4], [1, 2])[index][k % (2 if index != 1 else 1)]
        assert codes == [1000 * index + 100 * k + t for t in range(length)]
        assert episode.rewards.tolist() == [t + 1.0 for t in range(length)]
    # steps count over every sub-env, finished episodes or not
    in_progress = sum(len(trajectory[2]) for trajectory in agent._trajectories)
    assert agent.num_timesteps == sum(agent.episode_lengths) + in_progress


def test_the_first_reset_is_seeded_by_the_one_rule():
    env = scripted(AutoresetMode.NEXT_STEP)
    Reinforce(env, linear(None), seed=4).learn(30)
    for index, sub_env in enumerate(env.envs):
        assert sub_env.unwrapped.seeds[0] == env_seed(4) + index
        assert all(seed is None for seed in sub_env.unwrapped.seeds[1:])


def test_a_call_stops_at_the_first_episode_end_at_or_past_the_budget():
    env = scripted(AutoresetMode.SAME_STEP, ([3], [3], [3]))  # all end at vector steps 3, 6, ...
    agent = Reinforce(env, linear(None), seed=0)
    assert agent.learn(10).num_timesteps == 18  # 12 >= 10 at step 4, but episodes end at 6
    assert agent.progress.overshoot == 8
    assert agent.learn(10).num_timesteps == 27  # goal 10 + 10 = 20: next end at vector step 9
    assert len(agent.episode_returns) == 9


@pytest.mark.parametrize("mode", MODES)
def test_one_sub_env_is_the_single_env_reinforce_exactly(mode):
    for budget in ({"total_steps": 800}, {"episodes": 15}):
        single = Reinforce(gym.make("CartPole-v1"), seed=2).learn(**budget)
        vector = gym.make_vec("CartPole-v1", num_envs=1, vectorization_mode="sync",
                              vector_kwargs={"autoreset_mode": mode})
        agent = Reinforce(vector, seed=2).learn(**budget)
        assert agent.num_timesteps == single.num_timesteps
        assert agent.episode_returns == single.episode_returns
        np.testing.assert_array_equal(agent.policy.parameters, single.policy.parameters)


def test_batched_sampling_draws_what_sampling_one_by_one_draws():
    agent = Reinforce(gym.make_vec("CartPole-v1", num_envs=5, vectorization_mode="sync"), seed=0)
    agent.policy.parameters = make_rng(1).normal(size=agent.policy.num_parameters)
    observations = make_rng(2).normal(size=(5, 4))
    live = np.array([True, False, True, True, True])
    rng = make_rng(7)
    agent.action_rng = make_rng(7)
    actions = agent.act_batch(observations, live)
    expected = [agent.policy.sample(observations[i], rng) for i in np.flatnonzero(live)]
    assert actions[live].tolist() == expected and actions[1] == 0
    batch = batch_probabilities(agent.policy, observations)
    single = np.stack([agent.policy.probabilities(o) for o in observations])
    np.testing.assert_allclose(batch, single, rtol=1e-12)


def test_the_linear_softmax_batches_too():
    policy = LinearSoftmaxPolicy(observation_size=4, num_actions=3)
    policy.parameters = make_rng(0).normal(size=policy.num_parameters)
    observations = make_rng(1).normal(size=(6, 4))
    np.testing.assert_allclose(
        batch_probabilities(policy, observations),
        np.stack([policy.probabilities(o) for o in observations]), rtol=1e-12,
    )


def cartpole(n):
    return gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")


def test_same_seed_same_result_and_learning_in_pieces_equals_at_once(tmp_path):
    whole = Reinforce(cartpole(3), seed=1, episodes_per_update=3).learn(1200)
    again = Reinforce(cartpole(3), seed=1, episodes_per_update=3).learn(1200)
    pieces = Reinforce(cartpole(3), seed=1, episodes_per_update=3)
    pieces.learn(500).learn(300).learn(400)
    assert whole.num_updates > 5
    for other in (again, pieces):
        assert other.num_timesteps == whole.num_timesteps
        assert other.episode_returns == whole.episode_returns
        np.testing.assert_array_equal(other.policy.parameters, whole.policy.parameters)
    different = Reinforce(cartpole(3), seed=2, episodes_per_update=3).learn(1200)
    assert different.episode_returns != whole.episode_returns


def test_a_vector_reinforce_saves_and_loads_all_but_the_episodes_in_progress(tmp_path):
    agent = Reinforce(cartpole(3), seed=1, episodes_per_update=4).learn(700)
    path = tmp_path / "agent.safetensors"
    agent.save(path)
    loaded = Reinforce.load(path, env=cartpole(3))
    assert loaded.num_timesteps == agent.num_timesteps and loaded.num_updates == agent.num_updates
    np.testing.assert_array_equal(loaded.policy.parameters, agent.policy.parameters)
    assert len(loaded.batch) == len(agent.batch)  # finished episodes not yet learned from
    state = load_file(path).state
    assert state["vector"] == {"num_envs": 3, "autoreset_mode": "NextStep",
                               "episode_overshoot": 0}
    again = Reinforce.load(path, env=cartpole(3))
    loaded.learn(500)
    again.learn(500)  # new episodes, seeded from the seed and the step count: reproducible
    np.testing.assert_array_equal(loaded.policy.parameters, again.policy.parameters)
    with pytest.raises(FileFormatError, match="vector env of 3 sub-envs; pass env="):
        Reinforce.load(path)
    with pytest.raises(FileFormatError, match="the given one has 4"):
        Reinforce.load(path, env=cartpole(4))


def test_finite_differences_refuse_a_vector_env():
    with pytest.raises(ValueError, match="not a vector env"):
        FiniteDifference(cartpole(2))


def test_four_cartpoles_learn():
    agent = Reinforce(cartpole(4), seed=2, episodes_per_update=4).learn(8000)
    assert np.mean(agent.episode_returns[:20]) < 30
    assert np.mean(agent.episode_returns[-20:]) > 150


@pytest.mark.slow
def test_four_cartpoles_are_solved():
    from rlcore.evaluation import evaluate

    agent = Reinforce(cartpole(4), seed=0, episodes_per_update=4).learn(100_000)
    assert evaluate(agent, gym.make("CartPole-v1"), episodes=20, seed=123).mean_return >= 475
