"""Each agent's configuration: declared once, given as keywords or whole, saved whole."""

import dataclasses

import numpy as np
import pytest

from rlcore.bandits import (
    KLUCB,
    UCB1,
    EpsilonGreedy,
    EpsilonGreedyConfig,
    ExploreThenCommit,
    ExploreThenCommitConfig,
    GaussianThompsonSampling,
    KLUCBConfig,
    LinearThompsonSampling,
    LinUCB,
    LinUCBConfig,
    Softmax,
    SoftmaxConfig,
    ThompsonSampling,
    run_bandit,
)
from rlcore.configuration import config_to_dict, describe
from rlcore.envs.bandits import BernoulliBandit, LinearContextualBandit
from rlcore.saving import load_file
from rlcore.schedules import Exponential, Linear

AGENTS = [EpsilonGreedy, ExploreThenCommit, Softmax, UCB1, KLUCB, ThompsonSampling,
          GaussianThompsonSampling, LinUCB, LinearThompsonSampling]


@pytest.mark.parametrize("cls", AGENTS, ids=lambda cls: cls.__name__)
def test_every_agent_has_one_documented_configuration(cls):
    assert cls.config_class.__name__ == f"{cls.__name__}Config"
    sizes = (3, 2) if cls in (LinUCB, LinearThompsonSampling) else (3,)
    agent = cls(*sizes)
    assert agent.config == cls.config_class()
    assert all(info.doc for info in describe(cls.config_class))
    with pytest.raises(ValueError, match=rf"{cls.__name__} has no setting 'gamma'"):
        cls(*sizes, gamma=0.9)


def test_positional_keyword_and_whole_configurations_agree():
    assert EpsilonGreedy(3, 0.2).config == EpsilonGreedy(3, epsilon=0.2).config == (
        EpsilonGreedy(3, config=EpsilonGreedyConfig(epsilon=0.2)).config
    )
    assert ExploreThenCommit(3, 12).config == ExploreThenCommitConfig(explore_steps=12)
    assert LinUCB(3, 2, 0.5).config == LinUCBConfig(alpha=0.5)
    base = KLUCBConfig(exploration=3.0)
    assert KLUCB(3, config=base, exploration=1.0).config == dataclasses.replace(
        base, exploration=1.0
    )
    with pytest.raises(ValueError, match="KLUCB's config must be a KLUCBConfig"):
        KLUCB(3, config=LinUCBConfig())


def test_the_saved_configuration_is_sizes_seed_and_the_dataclass(tmp_path):
    agent = EpsilonGreedy(4, 0.3, step_size=0.5, seed=9)
    agent.save(tmp_path / "eg.safetensors")
    expected = {"num_arms": 4, "seed": 9, **config_to_dict(agent.config)}
    assert load_file(tmp_path / "eg.safetensors").config == expected
    assert EpsilonGreedy.load(tmp_path / "eg.safetensors").config == agent.config
    linear = LinUCB(3, 2, 0.5, regularization=2.0, seed=1)
    linear.save(tmp_path / "lin.safetensors")
    assert load_file(tmp_path / "lin.safetensors").config == {
        "num_arms": 3, "dimension": 2, "seed": 1, "alpha": 0.5, "regularization": 2.0
    }


@pytest.mark.parametrize(
    "agent",
    [EpsilonGreedy(5, Linear(1.0, 0.0, 100), seed=2),
     Softmax(5, Exponential(1.0, 0.99, 0.01), seed=2)],
    ids=["epsilon-greedy", "softmax"],
)
def test_schedules_are_followed_saved_and_resumed(tmp_path, agent):
    env = BernoulliBandit([0.1, 0.2, 0.3, 0.4, 0.9], seed=0)
    run_bandit(env, agent, 150, seed=0)
    agent.save(tmp_path / "agent.safetensors")
    loaded = type(agent).load(tmp_path / "agent.safetensors")
    assert loaded.config == agent.config
    for reward in np.random.default_rng(0).random(100) < 0.5:
        arm = agent.select()
        assert loaded.select() == arm
        agent.update(arm, float(reward))
        loaded.update(arm, float(reward))


def test_schedules_out_of_range_are_refused():
    with pytest.raises(ValueError, match=r"epsilon must stay in \[0, 1\]"):
        EpsilonGreedy(3, Linear(2.0, 0.0, 10))
    with pytest.raises(ValueError, match="temperature must stay above 0"):
        SoftmaxConfig(temperature=Linear(1.0, 0.0, 10))
    with pytest.raises(ValueError, match=r"epsilon must be a number in \[0, 1\]; got 2"):
        EpsilonGreedy(3, lambda t: 2.0).select()  # a plain function is checked when called


def test_a_file_with_an_unknown_setting_is_refused(tmp_path):
    from rlcore.saving import FileFormatError

    path = tmp_path / "ts.safetensors"
    ThompsonSampling(3).save(path)
    saved = load_file(path)
    from rlcore.saving import save_file

    save_file(path, saved.arrays, learner="ThompsonSampling",
              config={**saved.config, "prior_median": 1.0}, state=saved.state)
    with pytest.raises(FileFormatError, match="ThompsonSampling has no setting 'prior_median'"):
        ThompsonSampling.load(path)


def test_linear_agents_keep_their_sizes_as_arguments():
    env = LinearContextualBandit.random(3, 2, num_contexts=5, seed=0)
    agent = LinearThompsonSampling(3, 2, 0.2, seed=4)
    assert (agent.num_arms, agent.dimension, agent.config.scale) == (3, 2, 0.2)
    run_bandit(env, agent, 20, seed=0)
