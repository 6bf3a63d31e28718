"""The learner/environment loop shared by the model-based learners, resumable mid-episode.

One screen, in the chapter's order: act -> step -> update (learn from the step) -> callback.
``terminated`` ends an episode without bootstrapping; ``truncated`` (a time limit) ends it
too, but the learner is told only ``terminated``, so it bootstraps through truncation.

The loop's position (the current observation, the episode so far, the environment's state
and generator) is part of the learner's checkpoint, so a run stopped in the middle of an
episode and resumed equals one that was never stopped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
from tqdm import tqdm

from rlcore.budget import check_budget
from rlcore.envs import TabularEnv
from rlcore.seeding import generator_from_state, generator_state

__all__ = [
    "EpisodeProgress",
    "LoopLearner",
    "progress_from_dict",
    "progress_to_dict",
    "run_loop",
]


@dataclass
class EpisodeProgress:
    """Where the loop stands: the episode in progress (if any) and the steps taken."""

    steps: int = 0
    episodes: int = 0
    observation: int | None = None
    episode_return: float = 0.0
    episode_length: int = 0
    env_seeded: bool = False
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)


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
    seed = None if progress.env_seeded else learner.seed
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

    Whichever budget runs out first stops the loop. ``callback(learner)`` runs every
    ``callback.every`` steps (1 when it has no ``every``; the convention of
    :class:`rlcore.evaluation.ExactDiagnostics` and the tabular loop), at the start too,
    and stops the loop by returning False.
    """
    total_steps, episodes = check_budget(total_steps, episodes)
    progress = learner.progress
    step_goal = None if total_steps is None else progress.steps + total_steps
    episode_goal = None if episodes is None else progress.episodes + episodes
    every = int(getattr(callback, "every", 1)) if callback is not None else 0
    if callback is not None and every < 1:
        raise ValueError(f"callback.every must be a positive integer; got {every!r}")
    if every and progress.steps % every == 0 and callback(learner) is False:  # type: ignore[misc]
        return
    bar = tqdm(total=total_steps, disable=not show_progress, desc=type(learner).__name__)
    try:
        while (step_goal is None or progress.steps < step_goal) and (
            episode_goal is None or progress.episodes < episode_goal
        ):
            _step(learner)
            bar.update(1)
            if every and progress.steps % every == 0 and callback(learner) is False:  # type: ignore[misc]
                break
    finally:
        bar.close()


def _step(learner: LoopLearner) -> None:
    """One step of the chapter's loop: act, step the env, learn, book-keep the episode."""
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
