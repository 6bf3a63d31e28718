"""The compiled kernel against the reference path (fast=False), bit for bit.

Every case runs one learner twice from the same seed, once through the kernel and once
through act -> env.step -> update, and compares everything a run leaves behind: the
Q-table's bytes, the visit counts, the episodes, the episode in progress, the exploration
stream, and the env (its generator's state, its state, its step counts, lastaction).
"""

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.toy_text import TaxiEnv

from rlcore.envs import HallwayEnv, TabularEnv, mdp_from_gymnasium
from rlcore.mdp import TabularMDP
from rlcore.seeding import generator_state
from rlcore.tabular import (
    ExpectedSarsa,
    Exponential,
    Greedy,
    Linear,
    QLearning,
    Sarsa,
    VisitCount,
)

LEARNER_CLASSES = [QLearning, Sarsa, ExpectedSarsa]
SETTINGS: dict[str, Any] = {
    "learning_rate": VisitCount(0.8), "epsilon": Linear(1.0, 0.1, 2000), "seed": 11,
}

EnvFactory = Callable[[], gym.Env[Any, Any]]
ENVS: dict[str, EnvFactory] = {
    "FrozenLake 4x4": lambda: gym.make("FrozenLake-v1"),
    "FrozenLake 4x4 not slippery": lambda: gym.make("FrozenLake-v1", is_slippery=False),
    "FrozenLake 8x8": lambda: gym.make("FrozenLake-v1", map_name="8x8"),
    "FrozenLake 8x8 not slippery": lambda: gym.make(
        "FrozenLake-v1", map_name="8x8", is_slippery=False
    ),
    "FrozenLake custom map": lambda: gym.make(
        "FrozenLake-v1", desc=["SFFHF", "FHFFF", "FFFHG"], success_rate=0.7,
        max_episode_steps=30,
    ),
    "CliffWalking": lambda: gym.make("CliffWalking-v1"),
    "CliffWalking slippery": lambda: gym.make("CliffWalking-v1", is_slippery=True),
    "Taxi": lambda: gym.make("Taxi-v4"),
    "Taxi rainy": lambda: gym.make("Taxi-v4", is_rainy=True, max_episode_steps=60),
    "TabularEnv with a time limit": lambda: TabularEnv(
        mdp_from_gymnasium(gym.make("FrozenLake-v1")), max_episode_steps=40
    ),
    "TabularEnv without one": lambda: HallwayEnv(length=6),
    "TabularEnv under TimeLimit": lambda: gym.wrappers.TimeLimit(
        TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake-v1")), max_episode_steps=40), 25
    ),
    "gymnasium.make rlcore env": lambda: gym.make("rlcore/GridWorld-v0"),
}


def env_record(env: gym.Env[Any, Any]) -> dict[str, Any]:
    """What the env keeps that a step changes."""
    unwrapped: Any = env.unwrapped
    rng = unwrapped._np_random  # None before the first reset (np_random would make one)
    record: dict[str, Any] = {"rng": None if rng is None else generator_state(rng)}
    if isinstance(unwrapped, TabularEnv):
        record.update(state=unwrapped.state, elapsed=unwrapped._elapsed, done=unwrapped._done)
    else:
        state = getattr(unwrapped, "s", None)
        record.update(s=state, s_type=type(state), lastaction=getattr(unwrapped, "lastaction", 0))
        if isinstance(unwrapped, TaxiEnv):
            record.update(orientation=unwrapped.taxi_orientation, fickle=unwrapped.fickle_step)
    layer, limits = env, []
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, gym.wrappers.TimeLimit):
            limits.append(layer._elapsed_steps)
        if isinstance(layer, gym.wrappers.OrderEnforcing):
            limits.append(layer.has_reset)
        layer = layer.env
    record["wrappers"] = limits
    return record


def record(agent: Any) -> dict[str, Any]:
    """Everything a run leaves behind, the Q-table as bytes (so -0.0 and 0.0 differ)."""
    return {
        "q": agent.q_values.tobytes(),
        "visits": agent.visits.tobytes(),
        "steps": agent.num_timesteps,
        "returns": list(agent.episode_returns),
        "lengths": list(agent.episode_lengths),
        "progress": asdict(agent.progress),
        "stream": agent.explore_stream.state(),
        "env": env_record(agent.env),
        "stop": agent.last_stop,
    }


def assert_same(kernel: Any, reference: Any) -> None:
    assert kernel.last_path == "kernel" and reference.last_path == "reference"
    got, expected = record(kernel), record(reference)
    for key in expected:
        assert got[key] == expected[key], key


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
@pytest.mark.parametrize("env_name", list(ENVS))
def test_the_kernel_is_the_reference_bit_for_bit(env_name: str, cls: type) -> None:
    make = ENVS[env_name]
    kernel = cls(make(), **SETTINGS)
    reference = cls(make(), fast=False, **SETTINGS)
    assert kernel.fast_path and kernel.reference_reason is None
    assert not reference.fast_path and "fast=False" in (reference.reference_reason or "")
    for budget in (1, 1499, 1, 999):  # split across calls, mid-episode
        kernel.learn(budget)
        reference.learn(budget)
        assert_same(kernel, reference)


class Snapshots:
    """A callback that records the learner and its env at every call."""

    def __init__(self, every: int | None = None, every_episodes: int | None = None) -> None:
        if every is not None:
            self.every = every
        if every_episodes is not None:
            self.every_episodes = every_episodes
        self.seen: list[dict[str, Any]] = []

    def __call__(self, learner: Any) -> None:
        self.seen.append(record(learner))


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
@pytest.mark.parametrize("env_name", ["FrozenLake 4x4", "Taxi", "TabularEnv with a time limit"])
@pytest.mark.parametrize("points", [{"every": 7}, {"every_episodes": 3},
                                    {"every": 13, "every_episodes": 2}])  # fmt: skip
def test_callbacks_see_the_same_learner_and_env_on_both_paths(
    env_name: str, cls: type, points: dict[str, int]
) -> None:
    runs = []
    for fast in (True, False):
        callback = Snapshots(**points)
        agent = cls(ENVS[env_name](), fast=fast, **SETTINGS).learn(777, callback=callback)
        runs.append((agent, callback.seen))
    (kernel, seen_kernel), (reference, seen_reference) = runs
    assert_same(kernel, reference)
    assert len(seen_kernel) == len(seen_reference) > 1
    for index, (got, expected) in enumerate(zip(seen_kernel, seen_reference, strict=True)):
        for key in ("q", "visits", "steps", "returns", "progress", "stream", "env"):
            assert got[key] == expected[key], (index, key)


def test_a_callback_due_at_every_step_takes_the_reference_path() -> None:
    callback = Snapshots()  # neither attribute: every step
    agent = QLearning(gym.make("FrozenLake-v1"), **SETTINGS).learn(50, callback=callback)
    assert agent.last_path == "reference" and len(callback.seen) == 51
    assert agent.learn(50).last_path == "kernel"


@pytest.mark.parametrize(
    "schedules",
    [
        {"learning_rate": Linear(0.5, 0.01, 900), "epsilon": Exponential(1.0, 0.999, 0.05)},
        {"learning_rate": Exponential(0.9, 0.9995), "epsilon": VisitCount(0.6)},
        {"learning_rate": VisitCount(1.0), "exploration": Greedy(), "q_init": 1.0},
        {"learning_rate": 0.25, "epsilon": 0.0},
        {"learning_rate": 1.0, "epsilon": 1.0, "gamma": 1.0},
    ],
)
@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_every_schedule_runs_in_the_kernel(cls: type, schedules: dict[str, Any]) -> None:
    settings = {"seed": 5, **schedules}
    kernel = cls(ENVS["FrozenLake custom map"](), **settings).learn(2500)
    reference = cls(ENVS["FrozenLake custom map"](), fast=False, **settings).learn(2500)
    assert_same(kernel, reference)


def trap() -> TabularEnv:
    transitions = np.zeros((3, 2, 3))  # 0 <-> 1 forever, 2 is a dead end
    transitions[0, 0, 1] = transitions[0, 1, 2] = 1.0
    transitions[1, :, 0] = 1.0
    transitions[2, :, 2] = 1.0
    return TabularEnv(TabularMDP(transitions, np.ones((3, 2)), gamma=0.9))


@pytest.mark.parametrize(
    "rules",
    [
        {"total_steps": 5000, "stuck_steps": 15},
        {"total_steps": 5000, "stuck_steps": 15, "on_stuck": "reset"},
        {"total_steps": 5000, "stuck_steps": 15, "on_stuck": "reset", "episodes": 40},
        {"total_steps": 20000, "tol": 1e-9, "window": 300},
        {"episodes": 33, "total_steps": 20000},  # the trap never ends an episode
    ],
)
@pytest.mark.parametrize("make", [trap, ENVS["FrozenLake 4x4"], ENVS["Taxi"]])
def test_stopping_rules_fire_at_the_same_step(make: EnvFactory, rules: dict[str, Any]) -> None:
    settings = {"seed": 2, "learning_rate": 0.5, "epsilon": 0.3}
    kernel = Sarsa(make(), **settings).learn(**rules)
    reference = Sarsa(make(), fast=False, **settings).learn(**rules)
    assert_same(kernel, reference)
    kernel.learn(**rules)
    reference.learn(**rules)
    assert_same(kernel, reference)


def test_stuck_stop_names_the_states_of_the_loop() -> None:
    agent = QLearning(trap(), epsilon=0.0, seed=1).learn(1000, stuck_steps=20)
    reference = QLearning(trap(), epsilon=0.0, seed=1, fast=False).learn(1000, stuck_steps=20)
    assert agent.last_path == "kernel" and agent.last_stop is not None
    assert agent.last_stop == reference.last_stop
    # every state the episode entered: the loop 0 <-> 1, or the dead end 2 and the way in
    assert agent.last_stop.rule == "stuck" and agent.last_stop.states in ((0, 1), (0, 2), (2,))


class SaveAt:
    """A callback that saves the learner at one step."""

    def __init__(self, step: int, path: Path) -> None:
        self.every, self.step, self.path = step, step, path

    def __call__(self, learner: Any) -> None:
        if learner.num_timesteps == self.step:
            learner.save(self.path)


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "Taxi-v4", "rlcore/GridWorld-v0"])
def test_a_checkpoint_saved_mid_episode_by_the_kernel_resumes_exactly(
    cls: type, env_id: str, tmp_path: Path
) -> None:
    whole = cls(gym.make(env_id), **SETTINGS).learn(5000)
    kernel_file, reference_file = tmp_path / "kernel.safetensors", tmp_path / "ref.safetensors"
    reference = cls(gym.make(env_id), fast=False, **SETTINGS).learn(2000)
    while reference.progress.observation is None:  # on to the middle of an episode
        reference.learn(1)
    step = reference.num_timesteps
    reference.save(reference_file)
    cls(gym.make(env_id), **SETTINGS).learn(3000, callback=SaveAt(step, kernel_file))
    resumed = cls.load(kernel_file, env=gym.make(env_id))
    assert resumed.num_timesteps == step and resumed.progress.observation is not None
    assert record(resumed)["progress"] == record(cls.load(reference_file))["progress"]
    resumed.learn(5000 - step)
    assert resumed.last_path == "kernel"
    for key in ("q", "visits", "steps", "returns", "lengths", "progress", "stream"):
        assert record(resumed)[key] == record(whole)[key], key
    assert record(resumed)["env"]["rng"] == record(whole)["env"]["rng"]


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda: gym.wrappers.TransformReward(gym.make("FrozenLake-v1"), lambda r: 2 * r),
         "wrapped in TransformReward"),
        (lambda: gym.wrappers.RecordEpisodeStatistics(gym.make("Taxi-v4")),
         "wrapped in RecordEpisodeStatistics"),
        (lambda: gym.make("Taxi-v4", fickle_passenger=True), "fickle passenger"),
        (lambda: gym.wrappers.TimeLimit(gym.make("FrozenLake-v1"), 50), "wrapped in TimeLimit"),
    ],
)
def test_other_wrappers_and_options_fall_back_to_env_step(make: EnvFactory, reason: str) -> None:
    agent = QLearning(make(), seed=4)
    assert not agent.fast_path and reason in (agent.reference_reason or "")
    assert agent.learn(300).last_path == "reference"
    again = QLearning(make(), fast=False, seed=4).learn(300)
    assert agent.q_values.tobytes() == again.q_values.tobytes()


def test_an_env_rendering_every_step_takes_the_reference_path() -> None:
    agent = QLearning(gym.make("FrozenLake-v1", render_mode="human"))
    assert not agent.fast_path and "render_mode='human'" in (agent.reference_reason or "")


def test_the_default_chain_in_any_part_takes_the_kernel() -> None:
    for env in (gym.make("FrozenLake-v1", disable_env_checker=True),
                gym.make("FrozenLake-v1").env,  # no time limit
                gym.make("Taxi-v4").unwrapped):  # fmt: skip
        assert QLearning(env).fast_path


def test_softmax_takes_the_reference_path() -> None:
    agent = Sarsa(gym.make("FrozenLake-v1"), exploration="softmax", temperature=0.5)
    assert not agent.fast_path and "softmax" in (agent.reference_reason or "")
    assert agent.learn(100).last_path == "reference"


def test_the_env_left_behind_steps_on_as_the_reference_env() -> None:
    kernel = QLearning(gym.make("FrozenLake-v1", map_name="8x8"), **SETTINGS).learn(1234)
    reference = QLearning(gym.make("FrozenLake-v1", map_name="8x8"), fast=False, **SETTINGS)
    reference.learn(1234)
    for env in (kernel.env, reference.env):
        if kernel.progress.observation is None:
            env.reset()
    steps = [[env.step(action % 4)[:4] for action in range(40)]
             for env in (kernel.env, reference.env)]  # fmt: skip
    assert steps[0] == steps[1]
