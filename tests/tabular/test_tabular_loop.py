"""The learn contract: budgets, callback points and learn(a); learn(b) == learn(a + b)."""

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, TabularEnv, mdp_from_gymnasium
from rlcore.saving import load_file
from rlcore.tabular import ExpectedSarsa, Linear, QLearning, Sarsa, VisitCount

LEARNER_CLASSES = [QLearning, Sarsa, ExpectedSarsa]
SETTINGS = {"learning_rate": VisitCount(0.8), "epsilon": Linear(1.0, 0.1, 2000), "seed": 11}


def lake() -> TabularEnv:
    return TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake-v1")), max_episode_steps=40)


ENVS: dict[str, Callable[[], gym.Env[Any, Any]]] = {
    "TabularEnv": lake,
    "gymnasium.make": lambda: gym.make("FrozenLake-v1"),
}


def assert_same_learner(first: Any, second: Any, folder: Path) -> None:
    """Equal saved files: Q-table, visits, episodes, counters, streams, env and episode."""
    first.save(folder / "first.safetensors")
    second.save(folder / "second.safetensors")
    a, b = load_file(folder / "first.safetensors"), load_file(folder / "second.safetensors")
    assert (a.config, a.state) == (b.config, b.state)
    assert a.arrays.keys() == b.arrays.keys()
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("env_name", list(ENVS))
def test_two_calls_equal_one_call_split_mid_episode(
    cls: type, fast: bool, env_name: str, tmp_path: Path
) -> None:
    make = ENVS[env_name]
    whole = cls(make(), fast=fast, **SETTINGS).learn(2500)
    pieces = cls(make(), fast=fast, **SETTINGS).learn(1003)
    assert pieces.progress.observation is not None  # stopped in the middle of an episode
    pieces.learn(1497)
    assert whole.fast_path == pieces.fast_path == fast
    assert_same_learner(whole, pieces, tmp_path)
    assert whole.episode_returns == pieces.episode_returns
    assert whole.episode_lengths == pieces.episode_lengths


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_episode_budgets_add_up(cls: type, tmp_path: Path) -> None:
    whole = cls(lake(), **SETTINGS).learn(episodes=12)
    pieces = cls(lake(), **SETTINGS).learn(episodes=5).learn(episodes=7)
    assert len(whole.episode_returns) == 12 and whole.progress.observation is None
    assert_same_learner(whole, pieces, tmp_path)


class Recorder:
    """A callback that records (steps, finished episodes) at every call."""

    def __init__(self, **points: int) -> None:
        for name, value in points.items():
            setattr(self, name, value)
        self.calls: list[tuple[int, int]] = []

    def __call__(self, learner: Any) -> None:
        self.calls.append((learner.num_timesteps, len(learner.episode_returns)))


def test_callback_at_every_episodes_episode_ends() -> None:
    recorder = Recorder(every_episodes=2)
    agent = QLearning(HallwayEnv(), epsilon=0.5).learn(episodes=7, callback=recorder)
    ends = np.cumsum(agent.episode_lengths).tolist()
    assert recorder.calls == [(0, 0)] + [(ends[k - 1], k) for k in (2, 4, 6)]


def test_callback_at_steps_and_episodes_together_once_per_step() -> None:
    recorder = Recorder(every=3, every_episodes=1)
    agent = QLearning(HallwayEnv(), epsilon=0.5, seed=2).learn(30, callback=recorder)
    ends = set(np.cumsum(agent.episode_lengths).tolist())
    expected = [0, *sorted({step for step in range(1, 31) if step % 3 == 0 or step in ends})]
    assert [step for step, _ in recorder.calls] == expected


def test_callback_before_the_first_step_of_every_call() -> None:
    recorder = Recorder(every=10)
    agent = QLearning(HallwayEnv(), epsilon=0.5).learn(5)
    agent.learn(12, callback=recorder)
    assert [step for step, _ in recorder.calls] == [5, 10]  # the start (5), then 10; 17 is none
    recorder.calls.clear()
    agent.learn(3, callback=recorder)
    assert [step for step, _ in recorder.calls] == [17, 20]


def test_a_callback_returning_false_at_an_episode_end_stops_there() -> None:
    class StopAtThird:
        every_episodes = 1

        def __call__(self, learner: Any) -> bool:
            return len(learner.episode_returns) < 3

    agent = QLearning(HallwayEnv(), epsilon=0.5).learn(1000, callback=StopAtThird())
    assert agent.last_stop is not None and agent.last_stop.rule == "callback"
    assert len(agent.episode_returns) == 3 and agent.num_timesteps == sum(agent.episode_lengths)


def test_budgets_of_nothing_take_no_step() -> None:
    agent = QLearning(HallwayEnv()).learn(episodes=0)
    assert agent.num_timesteps == 0 and agent.last_stop is not None
    assert agent.last_stop.rule == "episodes"
    assert QLearning(HallwayEnv()).learn(0).num_timesteps == 0


@pytest.mark.parametrize(
    ("budget", "message"),
    [
        ({"total_steps": -1}, "total_steps must be an integer >= 0; got -1"),
        ({"total_steps": 2.5}, "total_steps must be an integer >= 0; got 2.5"),
        ({"episodes": True}, "episodes must be an integer >= 0; got True"),
    ],
)
def test_bad_budgets_are_refused_naming_the_value(budget: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        QLearning(HallwayEnv()).learn(**budget)


def test_bad_callback_points_are_refused() -> None:
    with pytest.raises(ValueError, match=r"callback\.every must be an integer >= 1; got 0"):
        QLearning(HallwayEnv()).learn(10, callback=Recorder(every=0))


def test_an_unknown_stopping_rule_is_refused_naming_the_rules() -> None:
    with pytest.raises(ValueError, match=r"learn has no setting 'tolerance' .*tol, window"):
        QLearning(HallwayEnv()).learn(10, tolerance=1e-3)
