"""The learn contract, the env-seeding rule and the configuration of both policy-search learners."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from rlcore.configuration import config_from_dict, config_to_dict, describe
from rlcore.envs import ChainEnv
from rlcore.policy_search import (
    POLICIES,
    FiniteDifference,
    FiniteDifferenceConfig,
    Reinforce,
    ReinforceConfig,
)
from rlcore.policy_search.baselines import BASELINES
from rlcore.policy_search.config import BASELINE_NAMES, OPTIMIZER_NAMES, POLICY_NAMES
from rlcore.policy_search.optimizers import OPTIMIZERS
from rlcore.saving import load_file
from rlcore.seeding import env_seed

MAKERS = {
    "finite-difference": lambda: FiniteDifference(gym.make("CartPole-v1"), "linear_softmax",
                                                  seed=3),
    "reinforce": lambda: Reinforce(gym.make("CartPole-v1"), "linear_softmax",
                                   episodes_per_update=3, seed=3),
}


def assert_same_files(first, second):
    a, b = load_file(first), load_file(second)
    assert (a.config, a.state) == (b.config, b.state)
    assert a.arrays.keys() == b.arrays.keys()
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_a_budget_split_mid_episode_runs_what_the_whole_budget_runs(tmp_path, name):
    whole = MAKERS[name]().learn(1500)
    split = MAKERS[name]().learn(600)
    assert split.num_timesteps > 600  # the split fell inside an episode, run to its end
    assert split.progress.overshoot == split.num_timesteps - 600
    split.learn(500).learn(400)
    whole.save(tmp_path / "whole.safetensors")
    split.save(tmp_path / "split.safetensors")
    assert_same_files(tmp_path / "whole.safetensors", tmp_path / "split.safetensors")
    assert whole.num_timesteps >= 1500 > whole.num_timesteps - whole.episode_lengths[-1]


def test_an_overshoot_larger_than_the_next_budget_runs_nothing():
    learner = Reinforce(ChainEnv(8), "tabular_softmax", seed=0).learn(1)
    steps, overshoot = learner.num_timesteps, learner.progress.overshoot
    assert overshoot == steps - 1 > 1
    learner.learn(1)
    assert (learner.num_timesteps, learner.progress.overshoot) == (steps, overshoot - 1)
    learner.learn(episodes=1)  # a call without a step budget carries nothing
    assert learner.progress.overshoot == 0


class Recorder:
    def __init__(self, every=None, every_episodes=None):
        if every is not None:
            self.every = every
        if every_episodes is not None:
            self.every_episodes = every_episodes
        self.seen = []

    def __call__(self, learner):
        self.seen.append((learner.num_timesteps, len(learner.episode_returns)))


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_callbacks_follow_the_callback_points(name):
    steps = MAKERS[name]()
    recorder = Recorder(every=100)
    steps.learn(1000, callback=recorder)
    ends = np.cumsum(steps.episode_lengths).tolist()
    crossed = [(end, i + 1) for i, end in enumerate(ends)
               if end // 100 > (ends[i - 1] if i else 0) // 100]
    assert recorder.seen == [(0, 0), *crossed]

    episodes = MAKERS[name]()
    recorder = Recorder(every_episodes=4)
    episodes.learn(episodes=10, callback=recorder)
    ends = np.cumsum(episodes.episode_lengths).tolist()
    assert recorder.seen == [(0, 0), (ends[3], 4), (ends[7], 8)]

    every = MAKERS[name]()
    stopper = Recorder()  # neither attribute: after every episode
    every.learn(episodes=3, callback=lambda learner: stopper(learner) or len(stopper.seen) < 3)
    assert [count for _, count in stopper.seen] == [0, 1, 2]  # False after the second stops


class SeedLog(gym.Wrapper):
    def __init__(self, env):
        super().__init__(env)
        self.seeds = []

    def reset(self, *, seed=None, options=None):
        self.seeds.append(seed)
        return self.env.reset(seed=seed, options=options)


def test_the_env_is_seeded_once_with_env_seed_then_continues():
    env = SeedLog(gym.make("CartPole-v1"))
    Reinforce(env, "linear_softmax", seed=5).learn(episodes=6)
    assert env.seeds == [env_seed(5)] + [None] * 5


def test_finite_differences_replay_the_first_row_streams_for_every_row():
    env = SeedLog(gym.make("CartPole-v1"))
    learner = FiniteDifference(env, "linear_softmax", episodes_per_estimate=2, seed=5)
    learner.learn(episodes=2 * learner.episodes_per_gradient)
    rows = learner.episodes_per_gradient // 2
    # episode 0 of every row of the first estimate is the env's first reset, replayed
    assert env.seeds[: 2 * rows : 2] == [env_seed(5)] * rows
    assert set(env.seeds[1::2]) == {None} and set(env.seeds[2 * rows :]) == {None}


class StartLog(gym.Wrapper):
    """Records where each episode's streams start: the env's seed or generator, the actions'."""

    def __init__(self, env):
        super().__init__(env)
        self.starts, self.learner = [], None

    def reset(self, *, seed=None, options=None):
        env_start = seed if seed is not None else self.env.unwrapped.np_random.bit_generator.state
        self.starts.append((str(env_start), str(self.learner.action_rng.bit_generator.state)))
        return self.env.reset(seed=seed, options=options)


def test_common_random_numbers_on_a_stochastic_env():
    # FrozenLake's slippery steps draw from the env's generator, and the rows' episodes differ
    # in length: episode j of every row must still start where episode j of row 0 started
    env = StartLog(gym.make("FrozenLake-v1"))
    learner = FiniteDifference(env, "tabular_softmax", perturbation=1.0,
                               episodes_per_estimate=3, seed=2)
    env.learner = learner
    learner.learn(episodes=2 * learner.episodes_per_gradient)
    rows, m = learner.episodes_per_gradient // 3, 3
    lengths = np.reshape(learner.episode_lengths, (2, rows, m))
    assert (lengths != lengths[:, :1]).any()  # the perturbations changed the episodes
    starts = np.reshape(np.array(env.starts, dtype=object), (2, rows, m, 2))
    assert (starts == starts[:, :1]).all()
    assert len({start for start in starts[:, 0].reshape(-1)}) == 2 * m * 2  # all distinct


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_resume_halfway_through_an_estimate_or_batch(tmp_path, name):
    whole = MAKERS[name]().learn(episodes=17)
    first = MAKERS[name]().learn(episodes=7)
    first.save(tmp_path / "first.safetensors")
    resumed = type(first).load(tmp_path / "first.safetensors").learn(episodes=10)
    whole.save(tmp_path / "whole.safetensors")
    resumed.save(tmp_path / "resumed.safetensors")
    assert_same_files(tmp_path / "whole.safetensors", tmp_path / "resumed.safetensors")


def test_the_configuration_is_declared_once_and_saved_whole(tmp_path):
    learner = FiniteDifference(gym.make("CartPole-v1"), step_size=0.5, seed=1)
    assert learner.config == FiniteDifferenceConfig(step_size=0.5)  # policy "auto", as given
    same = FiniteDifference(gym.make("CartPole-v1"), config=FiniteDifferenceConfig(step_size=0.5),
                            seed=1)
    assert same.config == learner.config
    learner.learn(episodes=3).save(tmp_path / "fd.safetensors")
    saved = load_file(tmp_path / "fd.safetensors")
    assert saved.config == {"seed": 1, **config_to_dict(learner.config)}
    assert saved.state["policy"] == {"name": "linear_softmax", "config": learner.policy.config()}
    assert FiniteDifference.load(tmp_path / "fd.safetensors").config == learner.config


def test_reinforce_keeps_the_older_baseline_forms():
    env = ChainEnv(4)
    assert Reinforce(env, "tabular_softmax", baseline=True).config.baseline == "running_mean"
    assert Reinforce(env, "tabular_softmax", baseline=False).baseline is None
    assert Reinforce(env, "tabular_softmax", baseline="learned").config.baseline == "learned"
    config = config_from_dict(ReinforceConfig, {"baseline": "none", "optimizer": "sgd"})
    assert dataclasses.replace(config, learning_rate=0.5).optimizer == "sgd"


def test_the_named_choices_are_the_registries():
    assert POLICY_NAMES == ("auto", *POLICIES)
    assert BASELINE_NAMES == (*BASELINES, "none")
    assert set(OPTIMIZER_NAMES) == set(OPTIMIZERS)
    infos = {info.name: info for info in describe(ReinforceConfig)}
    assert infos["baseline"].choices == BASELINE_NAMES and infos["gamma"].default == 0.99
    assert all(info.doc for config in (FiniteDifferenceConfig, ReinforceConfig)
               for info in describe(config))
