"""The deep learners' loop: act -> env.step -> store -> train -> sync, over whole episodes.

Every episode starts with ``env.reset(seed=...)`` for a seed drawn from the learner's
``env_rng``, and the actions of the episode in progress are recorded, so a checkpoint taken
mid-episode can rebuild the env's state exactly by replaying them (see
:mod:`rlcore.deep.checkpoint`). ``learn(a); learn(b)`` equals ``learn(a + b)``: every
interval counts the learner's global step, never the call's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from rlcore.seeding import generator_from_state, generator_state

__all__ = ["begin_episode", "loop_state", "replay_episode", "restore_loop_state", "run_loop"]


def begin_episode(learner: Any) -> None:
    """Reset the env with the next episode seed; clear the episode's record."""
    seed = int(learner.env_rng.integers(2**31 - 1))
    learner._observation, _ = learner.env.reset(seed=seed)
    learner._episode_seed = seed
    learner._episode_actions = []
    learner._episode_return = 0.0


def replay_episode(learner: Any, seed: int, actions: list[Any], episode_return: float) -> None:
    """Rebuild an episode in progress: reset with its seed and retake its actions."""
    observation, _ = learner.env.reset(seed=int(seed))
    for action in actions:
        observation, _, terminated, truncated, _ = learner.env.step(action)
        if terminated or truncated:
            raise RuntimeError("the env ended while replaying a saved episode: not deterministic")
    learner._observation = observation
    learner._episode_seed = int(seed)
    learner._episode_actions = list(actions)
    learner._episode_return = float(episode_return)


def loop_state(learner: Any, actions: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The loop's part of a checkpoint: arrays and JSON metadata.

    The arrays are the episode in progress's ``actions`` (as the caller stores them) and the
    learning curve; the metadata the two generators and where the episode stands.
    """
    arrays = {
        "episode/actions": actions,
        "history/returns": np.asarray(learner.episode_returns, dtype=np.float64),
        "history/lengths": np.asarray(learner.episode_lengths, dtype=np.int64),
    }
    metadata = {
        "explore_rng": generator_state(learner.explore_rng),
        "env_rng": generator_state(learner.env_rng),
        "episode": {
            "in_progress": learner._observation is not None,
            "seed": learner._episode_seed,
            "return": learner._episode_return,
        },
    }
    return arrays, metadata


def restore_loop_state(
    learner: Any, arrays: dict[str, np.ndarray], metadata: dict[str, Any]
) -> None:
    """Undo :func:`loop_state`: the generators, the curve, and the episode replayed."""
    learner.explore_rng = generator_from_state(metadata["explore_rng"])
    learner.env_rng = generator_from_state(metadata["env_rng"])
    learner.episode_returns = [float(x) for x in arrays["history/returns"]]
    learner.episode_lengths = [int(x) for x in arrays["history/lengths"]]
    episode = metadata["episode"]
    if episode["in_progress"]:
        saved = arrays["episode/actions"]
        actions = [int(a) for a in saved] if saved.dtype.kind == "i" else list(saved)
        replay_episode(learner, episode["seed"], actions, episode["return"])


def _every(callback: Callable[[Any], Any] | None) -> int:
    if callback is None:
        return 0
    every = getattr(callback, "every", 1)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"callback.every must be a positive integer; got {every!r}")
    return every


def run_loop(
    learner: Any,
    total_steps: int | None,
    episodes: int | None,
    callback: Callable[[Any], bool | None] | None,
    progress: bool,
) -> None:
    """Run ``learner`` for ``total_steps`` steps and/or ``episodes`` finished episodes."""
    stop_step = learner.num_timesteps + total_steps if total_steps is not None else math.inf
    stop_episodes = len(learner.episode_returns) + episodes if episodes is not None else math.inf
    every = _every(callback)
    if callback is not None and callback(learner) is False:
        return
    env, act, record = learner.env, learner.act, learner._record
    bar = tqdm(total=total_steps, unit="step", disable=not progress)
    try:
        while learner.num_timesteps < stop_step and len(learner.episode_returns) < stop_episodes:
            if learner._observation is None:
                begin_episode(learner)
            observation = learner._observation
            action = act(observation)
            next_observation, reward, terminated, truncated, _ = env.step(action)
            learner._episode_actions.append(action)
            learner._episode_return += float(reward)
            record(observation, action, reward, next_observation, terminated)
            if terminated or truncated:
                learner.episode_returns.append(learner._episode_return)
                learner.episode_lengths.append(len(learner._episode_actions))
                learner._observation = None
            else:
                learner._observation = next_observation
            if progress and learner.num_timesteps % 1000 == 0:
                bar.update(1000)
            if every and learner.num_timesteps % every == 0 and callback(learner) is False:  # type: ignore[misc]
                break
    finally:
        bar.close()
