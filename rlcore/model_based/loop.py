"""The learner/environment loop shared by the model-based learners, resumable mid-episode.

One screen, in the chapter's order: act -> step -> update (learn from the step) -> callback.
``terminated`` ends an episode without bootstrapping; ``truncated`` (a time limit) ends it
too, but the learner is told only ``terminated``, so it bootstraps through truncation.

It keeps the learn contract of :mod:`rlcore.budget`: the budget is a
:class:`~rlcore.budget.Budget`, the callback is called at the
:class:`~rlcore.budget.CallbackPoints`, and the env's first reset is seeded with
:func:`rlcore.seeding.env_seed` of the learner's seed (every later reset continues the env's
own generator).

The loop's position (the current observation, the episode so far, the environment's state
and generator) is part of the learner's checkpoint, so a run stopped in the middle of an
episode and resumed equals one that was never stopped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints, EpisodeRecord
from rlcore.envs import TabularEnv
from rlcore.seeding import env_seed, generator_from_state, generator_state

__all__ = [
    "EpisodeProgress",
    "LoopLearner",
    "progress_from_dict",
    "progress_to_dict",
    "run_loop",
]


@dataclass
class EpisodeProgress(EpisodeRecord):
    """Where the loop stands: the episode in progress (if any) and the steps taken."""

    steps: int = 0
    """Environment steps taken (all calls)."""
    episodes: int = 0
    """Episodes finished (all calls)."""
    observation: int | None = None
    """The state of the episode in progress; None between episodes."""
    episode_return: float = 0.0
    """Undiscounted reward of the episode in progress so far."""
    episode_length: int = 0
    """Steps of the episode in progress so far."""
    env_seeded: bool = False
    """Whether the env's first reset (the seeded one) has happened."""


class LoopLearner(Protocol):
    """What :func:`run_loop` needs of a learner."""

    env: gym.Env[Any, Any]
    seed: int
    progress: EpisodeProgress

    def act(self, observation: Any) -> int:
        """The action taken while learning."""

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step."""


def _start_episode(learner: LoopLearner) -> int:
    progress = learner.progress
    seed = None if progress.env_seeded else env_seed(learner.seed)
    observation, _ = learner.env.reset(seed=seed)
    progress.env_seeded = True
    progress.observation = int(observation)
    progress.episode_return, progress.episode_length = 0.0, 0
    return int(observation)


def run_loop(
    learner: LoopLearner,
    total_steps: int | None,
    episodes: int | None,
    callback: Callable[[Any], Any] | None = None,
    show_progress: bool = False,
) -> None:
    """Run ``learner`` for ``total_steps`` more steps and/or ``episodes`` more episodes.

    Whichever budget runs out first stops the loop, exactly there (mid-episode included: the
    next call goes on with the episode). ``callback(learner)`` is called before the first
    step and then at the :class:`~rlcore.budget.CallbackPoints` (after a step that brings
    the step count to a multiple of ``callback.every``, or that ends an episode bringing the
    episode count to a multiple of ``callback.every_episodes``; once per step at most);
    returning False stops the loop.
    """
    budget = Budget.of(total_steps, episodes)
    points = CallbackPoints(callback) if callback is not None else None
    progress = learner.progress
    step_goal = None if budget.total_steps is None else progress.steps + budget.total_steps
    episode_goal = None if budget.episodes is None else progress.episodes + budget.episodes
    if callback is not None and callback(learner) is False:
        return
    bar = tqdm(total=budget.total_steps, disable=not show_progress, desc=type(learner).__name__)
    try:
        while (step_goal is None or progress.steps < step_goal) and (
            episode_goal is None or progress.episodes < episode_goal
        ):
            ended = _step(learner)
            bar.update(1)
            if callback is None or points is None:
                continue
            due = points.at_step(progress.steps) or (ended and points.at_episode(progress.episodes))
            if due and callback(learner) is False:
                break
    finally:
        bar.close()


def _step(learner: LoopLearner) -> bool:
    """One step of the chapter's loop: act, step the env, learn, book-keep; whether it ended."""
    progress = learner.progress
    observation = progress.observation
    if observation is None:
        observation = _start_episode(learner)
    action = learner.act(observation)
    next_observation, reward, terminated, truncated, _ = learner.env.step(action)
    learner.update(observation, action, float(reward), next_observation, bool(terminated))
    progress.steps += 1
    progress.episode_return += float(reward)
    progress.episode_length += 1
    progress.observation = int(next_observation)
    if terminated or truncated:
        progress.returns.append(progress.episode_return)
        progress.lengths.append(progress.episode_length)
        progress.episodes += 1
        progress.observation = None
        return True
    return False


def progress_to_dict(progress: EpisodeProgress, env: gym.Env[Any, Any]) -> dict[str, Any]:
    """The loop's position as JSON, with the environment's generator and state."""
    unwrapped = env.unwrapped
    return {
        "steps": progress.steps,
        "episodes": progress.episodes,
        "observation": progress.observation,
        "episode_return": progress.episode_return,
        "episode_length": progress.episode_length,
        "env_seeded": progress.env_seeded,
        "returns": progress.returns,
        "lengths": progress.lengths,
        "env_rng": generator_state(unwrapped.np_random) if progress.env_seeded else None,
        "env_elapsed": _elapsed_steps(env),
    }


def _elapsed_steps(env: gym.Env[Any, Any]) -> list[int]:
    """Time-limit counters from the outermost wrapper inwards (TimeLimit, TabularEnv)."""
    counters = []
    layer: Any = env
    while True:
        for name in ("_elapsed_steps", "_elapsed"):
            if isinstance(getattr(layer, name, None), int):
                counters.append(int(getattr(layer, name)))
        if not hasattr(layer, "env"):
            return counters
        layer = layer.env


def progress_from_dict(data: dict[str, Any], env: gym.Env[Any, Any]) -> EpisodeProgress:
    """Rebuild the loop's position and put ``env`` back where the saved run left it.

    Resuming in the middle of an episode needs an environment that can be reset into a
    given state: a :class:`rlcore.envs.TabularEnv` (``reset(options={"state": s})``) or a
    Gymnasium toy-text env (its ``s`` attribute).
    """
    progress = EpisodeProgress(
        steps=int(data["steps"]),
        episodes=int(data["episodes"]),
        observation=data["observation"],
        episode_return=float(data["episode_return"]),
        episode_length=int(data["episode_length"]),
        env_seeded=bool(data["env_seeded"]),
        returns=[float(value) for value in data["returns"]],
        lengths=[int(value) for value in data["lengths"]],
    )
    observation = progress.observation
    size = getattr(env.observation_space, "n", None)
    if observation is not None and (
        isinstance(observation, bool) or not isinstance(observation, int)
        or size is None or not 0 <= observation < int(size)
    ):
        raise ValueError(
            f"the saved observation {observation!r} is outside {env.observation_space}"
        )
    if progress.observation is not None:
        unwrapped: Any = env.unwrapped
        if isinstance(unwrapped, TabularEnv):
            env.reset(options={"state": progress.observation})
        else:
            env.reset()
        if not isinstance(unwrapped, TabularEnv) and hasattr(unwrapped, "s"):
            unwrapped.s = progress.observation  # Gymnasium's toy text keeps its state in ``s``
        elif not isinstance(unwrapped, TabularEnv):
            raise ValueError(
                f"cannot resume {type(unwrapped).__name__} in the middle of an episode: it "
                "cannot be reset into a given state"
            )
        _restore_elapsed(env, list(data["env_elapsed"]))
    if data["env_rng"] is not None:
        env.unwrapped.np_random = generator_from_state(data["env_rng"])
    return progress


def _restore_elapsed(env: gym.Env[Any, Any], counters: list[int]) -> None:
    layer: Any = env
    while counters:
        for name in ("_elapsed_steps", "_elapsed"):
            if counters and isinstance(getattr(layer, name, None), int):
                setattr(layer, name, counters.pop(0))
        if not hasattr(layer, "env"):
            return
        layer = layer.env
