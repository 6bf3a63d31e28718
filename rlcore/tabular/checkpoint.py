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

from rlcore.envs import TabularEnv, env_for_file
from rlcore.exploration import exploration_from_dict
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.schedules import schedule_from_dict
from rlcore.seeding import generator_from_state, generator_state
from rlcore.tabular.streams import UniformStream

if TYPE_CHECKING:
    from rlcore.tabular.learners import TabularLearner

__all__ = ["load_learner", "save_learner"]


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
    state = {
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
    save_file(
        path,
        arrays,
        learner=type(learner).__name__,
        config=learner.hyperparameters(),
        state=state,
        env=learner.env,
    )


def load_learner(
    cls: type[TabularLearner], path: str | os.PathLike[str], env: gym.Env[Any, Any] | None
) -> TabularLearner:
    """Rebuild a learner saved by :func:`save_learner`, ready to go on learning."""
    from rlcore.tabular.learners import LEARNERS

    classes = {c.__name__: c for c in LEARNERS.values()}
    wanted = tuple(classes) if cls.__name__ == "TabularLearner" else cls.__name__
    saved = load_file(path, learner=wanted)
    env = env_for_file(saved, env)
    with saved.reading():
        learner = _construct(classes[saved.learner], env, saved.config)
        shape = learner.q_values.shape
        learner.q_values[...] = saved.array("q_values", shape=shape, kind="f")
        learner.visits[...] = saved.array("visits", shape=shape, kind="iu")
        returns = saved.array("episode_returns", kind="f")
        lengths = saved.array("episode_lengths", shape=returns.shape, kind="iu")
        learner.episode_returns = returns.tolist()
        learner.episode_lengths = lengths.tolist()
        learner.num_timesteps = _count(saved.state["num_timesteps"], "num_timesteps")
        learner._stream = UniformStream.from_state(saved.state["stream"])
        _restore_episode(learner, saved)
    return learner


def _count(value: Any, name: str, high: int | None = None) -> int:
    """A saved non-negative int (below ``high`` when given), or a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be a non-negative int; got {value!r}")
    if high is not None and value >= high:
        raise ValueError(f"{name} must be below {high}; got {value!r}")
    return value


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


def _restore_episode(learner: TabularLearner, saved: SavedFile) -> None:
    episode, snapshot = saved.state["episode"], saved.state["env"]
    learner._env_seeded = bool(saved.state["env_seeded"])
    observation = episode["observation"]
    learner._observation = (
        None if observation is None else _count(observation, "state", learner.num_states)
    )
    learner._episode_return = float(episode["return"])
    learner._episode_length = _count(episode["length"], "episode length")
    state, action = (int(value) for value in episode["pending"])
    if not (-1 <= state < learner.num_states and -1 <= action < learner.num_actions):
        raise ValueError(f"the pending step {episode['pending']!r} is outside the env's spaces")
    learner._pending = (state, action)
    if snapshot is None:
        return
    _count(snapshot["state"] if snapshot["state"] is not None else 0, "state", learner.num_states)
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
