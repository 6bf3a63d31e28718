"""Saving and loading tabular learners: safetensors arrays plus JSON metadata, atomically.

A checkpoint holds everything a run needs to go on exactly as if it had never stopped: the
Q-table, the visit counts (the position of visit-count schedules), the step count (the
position of step schedules), the episode statistics, the exploration stream's generator
state and position, the env generator's state and the episode in progress. Its
configuration is ``{"seed": seed, **config_to_dict(config)}``. Loading runs no code from
the file and builds only the learner classes its caller names.

An episode in progress is put back into the env when the env is an rlcore TabularEnv
(``reset(options={"state": s})``) or a Gymnasium toy-text env (its ``s`` attribute), and a
``TimeLimit`` wrapper's step count is restored; other envs start a new episode on resume.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from rlcore.configuration import config_from_dict, config_to_dict, describe
from rlcore.envs import TabularEnv, env_for_file
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.seeding import generator_from_state, generator_state
from rlcore.tabular.config import TabularConfig
from rlcore.tabular.loop import LoopLearner
from rlcore.tabular.simulator import STEP_COUNTERS
from rlcore.tabular.streams import UniformStream

__all__ = ["SavedLearner", "load_learner", "save_learner"]


class SavedLearner(LoopLearner, Protocol):
    """What saving and loading need of a tabular learner, beyond the loop's needs."""

    num_states: int

    @property
    def config(self) -> TabularConfig:
        """The hyperparameters."""


def _env_snapshot(learner: SavedLearner) -> dict[str, Any] | None:
    progress = learner.progress
    if not progress.env_seeded:
        return None
    return {
        "rng": generator_state(learner.env.unwrapped.np_random),
        "state": progress.observation,
        "elapsed": progress.episode_length,
    }


def save_learner(learner: SavedLearner, path: str | os.PathLike[str]) -> None:
    """Write ``learner`` to ``path`` (see the module docstring)."""
    progress = learner.progress
    arrays = {
        "q_values": learner.q_values,
        "visits": learner.visits,
        "episode_returns": np.asarray(learner.episode_returns, dtype=np.float64),
        "episode_lengths": np.asarray(learner.episode_lengths, dtype=np.int64),
    }
    state = {
        "num_timesteps": learner.num_timesteps,
        "stream": learner.explore_stream.state(),
        "env_seeded": progress.env_seeded,
        "env": _env_snapshot(learner),
        "episode": {
            "observation": progress.observation,
            "return": progress.episode_return,
            "length": progress.episode_length,
            "pending": list(progress.pending),
        },
    }
    save_file(
        path,
        arrays,
        learner=type(learner).__name__,
        config={"seed": learner.seed, **config_to_dict(learner.config)},
        state=state,
        env=learner.env,
    )


def load_learner(
    classes: Mapping[str, Callable[..., SavedLearner]],
    path: str | os.PathLike[str],
    env: gym.Env[Any, Any] | None,
) -> Any:
    """Rebuild a learner saved by :func:`save_learner`, ready to go on learning.

    ``classes``: the learner classes the file may hold, by name (the file's ``class`` picks
    one; any other name is refused).
    """
    wanted = next(iter(classes)) if len(classes) == 1 else tuple(classes)
    saved = load_file(path, learner=wanted)
    env = env_for_file(saved, env)
    with saved.reading():
        settings = dict(saved.config)
        seed = settings.pop("seed")
        missing = [info.name for info in describe(TabularConfig) if info.name not in settings]
        if missing:  # every setting is written, so a file without one is not ours
            raise KeyError(missing[0])
        config = config_from_dict(TabularConfig, settings, owner=saved.learner)
        learner = classes[saved.learner](env, seed=seed, config=config)
        shape = learner.q_values.shape
        learner.q_values[...] = saved.array("q_values", shape=shape, kind="f")
        learner.visits[...] = saved.array("visits", shape=shape, kind="iu")
        returns = saved.array("episode_returns", kind="f")
        lengths = saved.array("episode_lengths", shape=returns.shape, kind="iu")
        learner.episode_returns = returns.tolist()
        learner.episode_lengths = lengths.tolist()
        learner.num_timesteps = _count(saved.state["num_timesteps"], "num_timesteps")
        learner.explore_stream = UniformStream.from_state(saved.state["stream"])
        _restore_episode(learner, saved)
    return learner


def _count(value: Any, name: str, high: int | None = None) -> int:
    """A saved non-negative int (below ``high`` when given), or a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be a non-negative int; got {value!r}")
    if high is not None and value >= high:
        raise ValueError(f"{name} must be below {high}; got {value!r}")
    return value


def _restore_episode(learner: SavedLearner, saved: SavedFile) -> None:
    episode, snapshot = saved.state["episode"], saved.state["env"]
    progress = learner.progress
    progress.env_seeded = bool(saved.state["env_seeded"])
    observation = episode["observation"]
    progress.observation = (
        None if observation is None else _count(observation, "state", learner.num_states)
    )
    progress.episode_return = float(episode["return"])
    progress.episode_length = _count(episode["length"], "episode length")
    state, action = (int(value) for value in episode["pending"])
    if not (-1 <= state < learner.num_states and -1 <= action < learner.num_actions):
        raise ValueError(f"the pending step {episode['pending']!r} is outside the env's spaces")
    progress.pending = (state, action)
    if snapshot is None:
        return
    _count(snapshot["state"] if snapshot["state"] is not None else 0, "state", learner.num_states)
    in_episode = progress.observation is not None
    if in_episode and not _place(learner.env, int(snapshot["state"]), int(snapshot["elapsed"])):
        progress.observation = None  # this env cannot be put back mid-episode: start anew
    learner.env.unwrapped.np_random = generator_from_state(snapshot["rng"])


def _place(env: gym.Env[Any, Any], state: int, elapsed: int) -> bool:
    """Put ``env`` into ``state``, ``elapsed`` steps into an episode; False if it can't be."""
    unwrapped: Any = env.unwrapped
    if isinstance(unwrapped, TabularEnv):
        env.reset(options={"state": state})
    elif hasattr(unwrapped, "P") and hasattr(unwrapped, "initial_state_distrib"):  # toy text
        env.reset()  # the generator it draws from is replaced right after
        unwrapped.s = state
    else:
        return False
    layer: Any = env
    while layer is not None:
        for kind, counter in STEP_COUNTERS:  # the one table naming them
            if isinstance(layer, kind):
                setattr(layer, counter, elapsed)
        layer = layer.env if isinstance(layer, gym.Wrapper) else None
    return True
