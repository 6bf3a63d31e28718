import dataclasses
from pathlib import Path

import pytest

from rlcore.configuration import config_from_dict, config_to_dict, describe
from rlcore.envs import HallwayEnv
from rlcore.saving import FileFormatError, load_file, save_file
from rlcore.tabular import (
    EpsilonGreedy,
    ExpectedSarsa,
    ExpectedSarsaConfig,
    Greedy,
    Linear,
    QLearning,
    QLearningConfig,
    Sarsa,
    SarsaConfig,
    Softmax,
    TabularConfig,
    VisitCount,
    run_batched,
)


def test_one_class_under_three_names() -> None:
    assert QLearningConfig is SarsaConfig is ExpectedSarsaConfig is TabularConfig


def test_every_field_is_described_with_help_text() -> None:
    fields = {info.name: info for info in describe(TabularConfig)}
    assert list(fields) == [
        "learning_rate", "gamma", "epsilon", "exploration", "temperature", "q_init", "fast"
    ]
    assert all(info.doc for info in fields.values())
    assert fields["learning_rate"].kind == "schedule" and fields["fast"].kind == "bool"
    assert fields["exploration"].choices == ("epsilon_greedy", "greedy", "softmax")


def test_the_learner_reads_its_defaults_from_the_config() -> None:
    agent = QLearning(HallwayEnv())
    defaults = TabularConfig()
    assert agent.config == defaults
    assert agent.gamma == defaults.gamma and agent.q_init == defaults.q_init
    assert agent.learning_rate(0) == defaults.learning_rate
    assert isinstance(agent.exploration, EpsilonGreedy)
    assert agent.exploration.epsilon(0) == defaults.epsilon


def test_keywords_replace_the_given_config() -> None:
    base = QLearningConfig(gamma=0.5, epsilon=0.3)
    agent = Sarsa(HallwayEnv(), config=base, epsilon=0.2, seed=4)
    assert agent.config == dataclasses.replace(base, epsilon=0.2) and agent.seed == 4
    with pytest.raises(ValueError, match="Sarsa's config must be a TabularConfig"):
        Sarsa(HallwayEnv(), config={"gamma": 0.5})  # type: ignore[arg-type]


def test_the_config_is_read_only() -> None:
    agent = QLearning(HallwayEnv())
    with pytest.raises(AttributeError):
        agent.config = TabularConfig(gamma=0.5)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        agent.config.gamma = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("strategy", "fields"),
    [
        (Greedy(), {"exploration": "greedy"}),
        (Softmax(0.5), {"exploration": "softmax", "temperature": 0.5}),
        (EpsilonGreedy(Linear(1.0, 0.1, 100)),
         {"exploration": "epsilon_greedy", "epsilon": Linear(1.0, 0.1, 100)}),
    ],
)
def test_an_exploration_object_becomes_config_fields(strategy: object, fields: dict) -> None:
    agent = ExpectedSarsa(HallwayEnv(), exploration=strategy, epsilon=0.7)
    expected = {"epsilon": 0.7, **fields}
    assert {name: getattr(agent.config, name) for name in expected} == expected
    assert type(agent.exploration) is type(strategy)


def test_numbers_and_constant_schedules_are_one_value() -> None:
    from rlcore.schedules import Constant

    assert TabularConfig(learning_rate=Constant(0.5), gamma=1) == TabularConfig(learning_rate=0.5,
                                                                               gamma=1.0)
    assert isinstance(TabularConfig(gamma=1).gamma, float)


def test_dict_round_trip_keeps_schedules() -> None:
    config = TabularConfig(learning_rate=VisitCount(0.8), epsilon=Linear(1.0, 0.05, 500),
                           exploration="greedy", fast=False)
    data = config_to_dict(config)
    assert data["learning_rate"] == "visit_count:0.8" and data["epsilon"] == "linear:1.0,0.05,500"
    assert config_from_dict(TabularConfig, data) == config


def test_the_saved_config_is_the_seed_and_the_config(tmp_path: Path) -> None:
    agent = QLearning(HallwayEnv(), seed=5, learning_rate=VisitCount(0.8), exploration=Softmax(2.0))
    agent.save(tmp_path / "q.safetensors")
    saved = load_file(tmp_path / "q.safetensors")
    assert saved.config == {"seed": 5, **config_to_dict(agent.config)}
    loaded = QLearning.load(tmp_path / "q.safetensors", env=HallwayEnv())
    assert loaded.config == agent.config and loaded.seed == 5


def test_a_saved_config_missing_a_setting_is_refused(tmp_path: Path) -> None:
    QLearning(HallwayEnv()).save(tmp_path / "q.safetensors")
    saved = load_file(tmp_path / "q.safetensors")
    config = {key: value for key, value in saved.config.items() if key != "gamma"}
    save_file(tmp_path / "bad.safetensors", dict(saved.arrays), learner="QLearning",
              config=config, state=saved.state, env=HallwayEnv())
    with pytest.raises(FileFormatError, match="lacks the entry 'gamma'"):
        QLearning.load(tmp_path / "bad.safetensors", env=HallwayEnv())


def test_run_batched_takes_the_same_config() -> None:
    config = QLearningConfig(learning_rate=1.0, gamma=0.9, epsilon=0.5)
    by_config = run_batched(HallwayEnv(), seeds=[3], total_steps=300, config=config)
    by_keywords = run_batched(HallwayEnv(), seeds=[3], total_steps=300, learning_rate=1.0,
                              gamma=0.9, epsilon=0.5)
    single = QLearning(HallwayEnv(), seed=3, config=config).learn(300)
    assert (by_config.q_values[0] == single.q_values).all()
    assert (by_keywords.q_values == by_config.q_values).all()
    with pytest.raises(ValueError, match="run_batched has no setting 'alpha'"):
        run_batched(HallwayEnv(), seeds=1, total_steps=10, alpha=0.5)
    with pytest.raises(ValueError, match="epsilon-greedy and greedy exploration; got 'softmax'"):
        run_batched(HallwayEnv(), seeds=1, total_steps=10, exploration="softmax")
