"""The contract every model-based learner keeps: its configuration, learn, seeds, callbacks."""

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from rlcore.configuration import config_to_dict, describe
from rlcore.envs import HallwayEnv
from rlcore.model_based import (
    DynaQ,
    DynaQConfig,
    ModelBasedAgent,
    ModelBasedConfig,
    PrioritizedSweeping,
    PrioritizedSweepingConfig,
)
from rlcore.saving import load_file
from rlcore.schedules import Constant, Linear
from rlcore.seeding import env_seed, make_rng, spawn_seeds

#: name -> (class, its configuration class, settings that make a run explore)
LEARNERS: dict[str, tuple[Any, Any, dict[str, Any]]] = {
    "ModelBasedAgent": (ModelBasedAgent, ModelBasedConfig, {"epsilon": Linear(1.0, 0.1, 300)}),
    "DynaQ": (DynaQ, DynaQConfig, {"planning_steps": 3, "epsilon": 0.3}),
    "PrioritizedSweeping": (
        PrioritizedSweeping, PrioritizedSweepingConfig, {"planning_steps": 3, "epsilon": 0.3}
    ),
}


# -- learn(a); learn(b) == learn(a + b) ------------------------------------------------------
@pytest.mark.parametrize("name", LEARNERS)
def test_a_budget_split_mid_episode_gives_the_same_learner(
    tmp_path: Path, assert_same_checkpoint, name: str
) -> None:
    cls, _, settings = LEARNERS[name]
    whole = cls(gym.make("FrozenLake-v1"), seed=3, **settings).learn(700)
    split = cls(gym.make("FrozenLake-v1"), seed=3, **settings).learn(291)
    assert split.progress.observation is not None  # stopped in the middle of an episode
    split.learn(409)
    whole.save(tmp_path / "whole.safetensors")
    split.save(tmp_path / "split.safetensors")
    assert_same_checkpoint(tmp_path / "whole.safetensors", tmp_path / "split.safetensors")


@pytest.mark.parametrize("name", LEARNERS)
def test_an_episode_budget_split_gives_the_same_learner(name: str) -> None:
    cls, _, settings = LEARNERS[name]
    whole = cls(gym.make("FrozenLake-v1"), seed=5, **settings).learn(episodes=7)
    split = cls(gym.make("FrozenLake-v1"), seed=5, **settings).learn(episodes=3)
    split.learn(episodes=4)
    np.testing.assert_array_equal(split.q_values, whole.q_values)
    assert (split.num_timesteps, split.episode_lengths) == (whole.num_timesteps,
                                                            whole.episode_lengths)
    assert len(whole.episode_lengths) == 7


def test_both_budgets_stop_at_the_first_that_runs_out() -> None:
    agent = DynaQ(gym.make("FrozenLake-v1"), seed=0, epsilon=0.5)
    agent.learn(10_000, episodes=2)
    assert len(agent.episode_returns) == 2 and agent.num_timesteps == sum(agent.episode_lengths)
    agent.learn(5, episodes=100)
    assert agent.num_timesteps == sum(agent.episode_lengths[:2]) + 5


# -- one configuration dataclass per learner --------------------------------------------------
@pytest.mark.parametrize("name", LEARNERS)
def test_config_is_the_dataclass_with_the_keywords_over_it(name: str) -> None:
    cls, config_class, _ = LEARNERS[name]
    assert cls(HallwayEnv()).config == config_class()
    learner = cls(HallwayEnv(), config=config_class(gamma=0.5), epsilon=0.25)
    assert learner.config == config_class(gamma=0.5, epsilon=0.25)
    assert learner.gamma == 0.5
    with pytest.raises(ValueError, match=f"{name} has no setting 'gama' \\(its settings: .*gamma"):
        cls(HallwayEnv(), gama=0.5)
    with pytest.raises(ValueError, match=f"{name}'s config must be a {config_class.__name__}"):
        cls(HallwayEnv(), config={"gamma": 0.5})


@pytest.mark.parametrize("name", LEARNERS)
def test_every_field_has_a_help_text(name: str) -> None:
    _, config_class, _ = LEARNERS[name]
    assert all(info.doc for info in describe(config_class))


@pytest.mark.parametrize("name", LEARNERS)
def test_the_saved_config_is_the_seed_and_the_dataclass(tmp_path: Path, name: str) -> None:
    cls, _, settings = LEARNERS[name]
    learner = cls(gym.make("FrozenLake-v1"), seed=9, **settings).learn(20)
    learner.save(tmp_path / "learner.safetensors")
    saved = load_file(tmp_path / "learner.safetensors")
    assert saved.config == {"seed": 9, **config_to_dict(learner.config)}
    loaded = cls.load(tmp_path / "learner.safetensors")
    assert (loaded.config, loaded.seed) == (learner.config, 9)


def test_numbers_are_kept_as_plain_floats_and_ints() -> None:
    config = DynaQConfig(gamma=np.float32(0.5), planning_steps=np.int64(4), epsilon=1)
    assert type(config.gamma) is float and type(config.planning_steps) is int
    assert type(config.epsilon) is float
    assert DynaQConfig(epsilon=Constant(0.2)) == DynaQConfig(epsilon=0.2)
    assert DynaQConfig(learning_rate=Linear(1.0, 0.1, 10)).learning_rate == Linear(1.0, 0.1, 10)


def test_smoothing_none_stays_none_in_the_config_and_resolves_per_model() -> None:
    lake = ModelBasedAgent(gym.make("FrozenLake-v1"))
    assert lake.config.smoothing is None and lake.smoothing == 1 / 16
    rmax = ModelBasedAgent(HallwayEnv(), exploration="rmax")
    assert rmax.smoothing == 0.0 and rmax.max_reward == 1000.0
    assert rmax.config.max_reward is None
    assert ModelBasedAgent(HallwayEnv(), smoothing=1.0).smoothing == 1.0


# -- one env-seeding rule -------------------------------------------------------------------
class RecordResets(gym.Wrapper):
    """Records the seed of every reset."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seeds: list[int | None] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        self.seeds.append(seed)
        return super().reset(seed=seed, options=options)


@pytest.mark.parametrize("name", LEARNERS)
def test_the_first_reset_gets_env_seed_and_later_ones_none(name: str) -> None:
    cls, _, _ = LEARNERS[name]
    env = RecordResets(gym.make("FrozenLake-v1"))
    cls(env, seed=7).learn(episodes=3)
    assert env.seeds == [env_seed(7), None, None]


@pytest.mark.parametrize("name", LEARNERS)
def test_the_generators_take_the_other_children_of_the_seed(name: str) -> None:
    cls, _, _ = LEARNERS[name]
    learner = cls(HallwayEnv(), seed=7)
    children = spawn_seeds(7, 3)  # child 1 seeds the env
    for name_, child in zip(cls.generator_names, (children[0], children[2]), strict=False):
        state = getattr(learner, name_).bit_generator.state
        assert state == make_rng(child).bit_generator.state, name_


# -- callbacks at the CallbackPoints ----------------------------------------------------------
class Recorder:
    """Records (steps, episodes) at every call; returns False at ``stop_at`` steps."""

    def __init__(self, every: int | None = None, every_episodes: int | None = None,
                 stop_at: int | None = None) -> None:
        self.every, self.every_episodes, self.stop_at = every, every_episodes, stop_at
        self.points: list[tuple[int, int]] = []

    def __call__(self, learner: Any) -> bool:
        self.points.append((learner.num_timesteps, len(learner.episode_returns)))
        return learner.num_timesteps != self.stop_at


def _episode_ends(learner: Any) -> list[tuple[int, int]]:
    ends = np.cumsum(learner.episode_lengths).tolist()
    return [(int(step), episode) for episode, step in enumerate(ends, start=1)]


@pytest.mark.parametrize("name", LEARNERS)
def test_callback_every_steps_and_every_episodes(name: str) -> None:
    cls, _, _ = LEARNERS[name]
    steps = Recorder(every=25)
    learner = cls(gym.make("FrozenLake-v1"), seed=1, epsilon=0.5).learn(100, callback=steps)
    assert [step for step, _ in steps.points] == [0, 25, 50, 75, 100]
    episodes = Recorder(every_episodes=2)
    learner = cls(gym.make("FrozenLake-v1"), seed=1, epsilon=0.5).learn(100, callback=episodes)
    expected = [(0, 0)] + [end for end in _episode_ends(learner) if end[1] % 2 == 0]
    assert episodes.points == expected and len(expected) > 2
    both = Recorder(every=25, every_episodes=2)
    cls(gym.make("FrozenLake-v1"), seed=1, epsilon=0.5).learn(100, callback=both)
    at_steps = {(step, sum(1 for end in _episode_ends(learner) if end[0] <= step))
                for step in (0, 25, 50, 75, 100)}
    assert both.points == sorted(at_steps | set(expected))  # once per step at most


def test_a_callback_returning_false_stops_learn_there() -> None:
    recorder = Recorder(every=10, stop_at=30)
    agent = ModelBasedAgent(HallwayEnv(), seed=0).learn(100, callback=recorder)
    assert agent.num_timesteps == 30 and recorder.points[-1][0] == 30
    with pytest.raises(ValueError, match=r"callback\.every must be an integer >= 1; got 0"):
        agent.learn(10, callback=Recorder(every=0))
