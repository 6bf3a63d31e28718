"""Saving and loading tabular learners: safetensors arrays plus JSON metadata, atomically.

A checkpoint holds everything a run needs to go on exactly as if it had never stopped: the
Q-table, the visit counts (the position of visit-count schedules), the step count (the
position of step schedules), the episode statistics, the exploration stream's generator
state and position, the env generator's state and the episode in progress. Loading runs no
code from the file.

An episode in progress is put back into the env when the env is an rlcore TabularEnv
(``reset(options={"state": s})``) or a Gymnasium toy-text env (its ``s`` attribute), and a
``TimeLimit`` wrapper's step count is restored; other envs start a new episode on resume.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from rlcore.envs import TabularEnv
from rlcore.saving import load_file, save_file
from rlcore.seeding import generator_from_state, generator_state
from rlcore.tabular.exploration import exploration_from_dict
from rlcore.tabular.schedules import schedule_from_dict
from rlcore.tabular.streams import UniformStream

if TYPE_CHECKING:
    from rlcore.tabular.learners import TabularLearner

__all__ = ["load_learner", "save_learner"]


def _env_id(env: gym.Env[Any, Any]) -> str | None:
    spec = getattr(env, "spec", None)
    return None if spec is None else str(spec.id)


def _env_snapshot(learner: TabularLearner) -> dict[str, Any] | None:
    if not learner._env_seeded:
        return None
    if learner._simulator is not None:
        return learner._simulator.snapshot()
    return {
        "rng": generator_state(learner.env.unwrapped.np_random),
        "state": learner._observation,
        "elapsed": learner._episode_length,
    }


def save_learner(learner: TabularLearner, path: str | os.PathLike[str]) -> None:
    """Write ``learner`` to ``path`` (see the module docstring)."""
    arrays = {
        "q_values": learner.q_values,
        "visits": learner.visits,
        "episode_returns": np.asarray(learner.episode_returns, dtype=np.float64),
        "episode_lengths": np.asarray(learner.episode_lengths, dtype=np.int64),
    }
    metadata = {
        "learner": type(learner).__name__,
        "hyperparameters": learner.hyperparameters(),
        "env_id": _env_id(learner.env),
        "num_timesteps": learner.num_timesteps,
        "stream": learner._stream.state(),
        "env_seeded": learner._env_seeded,
        "env": _env_snapshot(learner),
        "episode": {
            "observation": learner._observation,
            "return": learner._episode_return,
            "length": learner._episode_length,
            "pending": list(learner._pending),
        },
    }
    save_file(path, arrays, metadata)


def load_learner(
    cls: type[TabularLearner], path: str | os.PathLike[str], env: gym.Env[Any, Any] | None
) -> TabularLearner:
    """Rebuild a learner saved by :func:`save_learner`, ready to go on learning."""
    arrays, metadata = load_file(path)
    saved = metadata["learner"]
    if saved != cls.__name__ and cls.__name__ != "TabularLearner":
        raise ValueError(f"{os.fspath(path)!r} holds a {saved}, not a {cls.__name__}")
    from rlcore.tabular.learners import LEARNERS

    learner_class = {c.__name__: c for c in LEARNERS.values()}[saved]
    if env is None:
        if metadata["env_id"] is None:
            raise ValueError(f"{os.fspath(path)!r} names no registered env id; pass env=")
        env = gym.make(metadata["env_id"])
    learner = _construct(learner_class, env, metadata["hyperparameters"])
    if learner.q_values.shape != arrays["q_values"].shape:
        raise ValueError(
            f"the saved Q-table has shape {arrays['q_values'].shape}; this env needs "
            f"{learner.q_values.shape}"
        )
    learner.q_values[...] = arrays["q_values"]
    learner.visits[...] = arrays["visits"]
    learner.episode_returns = arrays["episode_returns"].tolist()
    learner.episode_lengths = arrays["episode_lengths"].tolist()
    learner.num_timesteps = int(metadata["num_timesteps"])
    learner._stream = UniformStream.from_state(metadata["stream"])
    _restore_episode(learner, metadata)
    return learner


def _construct(
    learner_class: type[TabularLearner], env: gym.Env[Any, Any], hyper: dict[str, Any]
) -> TabularLearner:
    return learner_class(
        env,
        learning_rate=schedule_from_dict(hyper["learning_rate"]),
        gamma=hyper["gamma"],
        exploration=exploration_from_dict(hyper["exploration"]),
        q_init=hyper["q_init"],
        seed=hyper["seed"],
        fast=hyper["fast"],
    )


def _restore_episode(learner: TabularLearner, metadata: dict[str, Any]) -> None:
    episode, snapshot = metadata["episode"], metadata["env"]
    learner._env_seeded = bool(metadata["env_seeded"])
    learner._observation = episode["observation"]
    learner._episode_return = float(episode["return"])
    learner._episode_length = int(episode["length"])
    learner._pending = (int(episode["pending"][0]), int(episode["pending"][1]))
    if snapshot is None:
        return
    in_episode = learner._observation is not None
    if learner._simulator is not None:
        learner._simulator.restore(snapshot, in_episode)
        return
    if in_episode and not _place(learner.env, int(snapshot["state"]), int(snapshot["elapsed"])):
        learner._observation = None  # this env cannot be put back mid-episode: start anew
    learner.env.unwrapped.np_random = generator_from_state(snapshot["rng"])


def _place(env: gym.Env[Any, Any], state: int, elapsed: int) -> bool:
    """Put ``env`` into ``state``, ``elapsed`` steps into an episode; False if it can't be."""
    unwrapped: Any = env.unwrapped
    if isinstance(unwrapped, TabularEnv):
        env.reset(options={"state": state})
        unwrapped._elapsed = elapsed  # the env's own time limit counter
    elif hasattr(unwrapped, "P") and hasattr(unwrapped, "initial_state_distrib"):  # toy text
        env.reset()  # the generator it draws from is replaced right after
        unwrapped.s = state
    else:
        return False
    current: Any = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, gym.wrappers.TimeLimit):
            setattr(current, "_elapsed_steps", elapsed)  # noqa: B010 - the wrapper's counter
        current = current.env
    return True
