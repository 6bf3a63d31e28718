"""The greedy policy's changes: logged alike by the reference, the kernel and the batch."""

import gymnasium as gym
import numpy as np
import pytest

from rlcore.budget import GreedyLog
from rlcore.envs import HallwayEnv, TabularEnv, random_mdp
from rlcore.tabular import ExpectedSarsa, QLearning, Sarsa
from rlcore.tabular.batched import BatchedRun

LEARNERS = (QLearning, Sarsa, ExpectedSarsa)
SETTINGS = {"learning_rate": 0.5, "epsilon": 0.3}


class AskChanges:
    """A callback that asks for the greedy changes and keeps them (every ``every`` steps)."""

    greedy_changes = True

    def __init__(self, every: int) -> None:
        self.every = every
        self.taken: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def __call__(self, learner: object) -> None:
        self.taken.append(learner.greedy_log.take())  # type: ignore[attr-defined]


def logged(learner_class: type, make_env, seed: int, steps: int, **settings):
    """(learner, (steps, states, actions) of every change in a run of ``steps``)."""
    callback = AskChanges(settings.pop("every", 250))
    learner = learner_class(make_env(), seed=seed, **{**SETTINGS, **settings})
    learner.learn(steps, callback=callback)
    callback.taken.append(learner.greedy_log.take())
    return learner, tuple(np.concatenate(column) for column in zip(*callback.taken, strict=True))


ENVS = {
    "hallway": HallwayEnv,
    "random": lambda: TabularEnv(random_mdp(12, 3, seed=4), max_episode_steps=30),
    "frozenlake": lambda: gym.make("FrozenLake-v1"),
}


def test_greedy_log_records_and_takes_in_order() -> None:
    log = GreedyLog(np.zeros(4, dtype=np.int64))
    log.record(1, 2, 1)
    log.extend(np.array([3, 4]), np.array([0, 1]), np.array([2, 2]))
    log.record(6, 3, 1)
    steps, states, actions = log.take()
    assert (steps.tolist(), states.tolist(), actions.tolist()) == (
        [1, 3, 4, 6], [2, 0, 1, 3], [1, 2, 2, 1],
    )  # fmt: skip
    assert steps.dtype == np.int64 and len(log) == 0 and log.take()[0].size == 0
    assert log.initial.tolist() == [0, 0, 0, 0]


def test_hand_worked_one_state_hallway() -> None:
    # s0 alone: left pays 1, right 1000, both end the episode. From Q = 0 the greedy action
    # is left (the first arg max); a left step makes Q(s0, left) = 1 (no change), the first
    # right step Q(s0, right) = 1000: the one change, at the step of the first 1000.
    learner, (steps, states, actions) = logged(
        QLearning, lambda: HallwayEnv(1), seed=2, steps=40, learning_rate=1.0, epsilon=0.8
    )
    first_right = learner.episode_returns.index(1000.0) + 1  # one step per episode
    assert first_right > 1  # this seed tries left first
    assert (steps.tolist(), states.tolist(), actions.tolist()) == ([first_right], [0], [1])


@pytest.mark.parametrize("learner_class", LEARNERS)
@pytest.mark.parametrize("env_name", list(ENVS))
def test_kernel_and_reference_log_the_same_changes(learner_class: type, env_name: str) -> None:
    make_env = ENVS[env_name]
    kernel, kernel_log = logged(learner_class, make_env, 3, 3000, every=700)
    reference, reference_log = logged(learner_class, make_env, 3, 3000, every=700, fast=False)
    every_step, every_step_log = logged(learner_class, make_env, 3, 3000, every=1)
    assert (kernel.last_path, reference.last_path, every_step.last_path) == (
        "kernel", "reference", "reference",
    )  # fmt: skip
    assert kernel_log[0].size > 3
    for column in range(3):
        np.testing.assert_array_equal(kernel_log[column], reference_log[column])
        np.testing.assert_array_equal(kernel_log[column], every_step_log[column])
    np.testing.assert_array_equal(kernel.q_values, reference.q_values)  # logging only reads Q
    assert np.all(np.diff(kernel_log[0]) > 0)  # one change per step at most
    np.testing.assert_array_equal(kernel.greedy_log.greedy, kernel.q_values.argmax(axis=1))


def test_the_kernel_hands_back_when_its_log_is_full() -> None:
    from rlcore.tabular import loop

    make_env = ENVS["random"]
    _, expected = logged(QLearning, make_env, 1, 20_000, every=20_000)
    room = loop.LOG_ROOM
    try:
        loop.LOG_ROOM = 8
        learner, found = logged(QLearning, make_env, 1, 20_000, every=20_000)
    finally:
        loop.LOG_ROOM = room
    assert learner.last_path == "kernel" and expected[0].size > 8
    for column in range(3):
        np.testing.assert_array_equal(found[column], expected[column])


def test_logging_follows_the_callback() -> None:
    class Once(AskChanges):
        def __call__(self, learner: object) -> None:
            self.taken.append(learner.greedy_log)  # type: ignore[arg-type, attr-defined]
            self.greedy_changes = False

    learner = QLearning(HallwayEnv(), seed=0, **SETTINGS)
    once = Once(10)
    learner.learn(100, callback=once)
    assert once.taken[0] is not None and once.taken[1:] == [None] * 10
    assert learner.greedy_log is None  # stopped after the first call
    learner.learn(100, callback=AskChanges(10))
    assert learner.greedy_log is not None
    learner.learn(100)
    assert learner.greedy_log is None  # nobody asks


@pytest.mark.parametrize("learner_name", ["q_learning", "sarsa", "expected_sarsa"])
def test_batched_log_is_the_single_runs_log(learner_name: str) -> None:
    from rlcore.tabular.learners import LEARNERS as BY_NAME

    seeds = [3, 5, 9]
    run = BatchedRun(gym.make("FrozenLake-v1"), seeds=seeds, learner=learner_name,
                     greedy_changes=True, **SETTINGS)  # fmt: skip
    run.advance(1000)
    first = [view.greedy_log.take() for view in run.views]
    run.advance(3000)
    for index, seed in enumerate(seeds):
        _, single = logged(BY_NAME[learner_name], ENVS["frozenlake"], seed, 3000, every=1234)
        rest = run.views[index].greedy_log.take()
        batch = [np.concatenate(pair) for pair in zip(first[index], rest, strict=True)]
        for column in range(3):
            np.testing.assert_array_equal(batch[column], single[column])


def test_batched_views_stop_logging_when_told() -> None:
    run = BatchedRun(HallwayEnv(), seeds=2, greedy_changes=True, **SETTINGS)
    run.advance(100)
    for view in run.views:
        view.greedy_log = None
    run.advance(200)
    assert not run.batch.log_on
    assert BatchedRun(HallwayEnv(), seeds=2).views[0].greedy_log is None
