"""The files of both policy-search learners: :func:`save_learner` and :func:`rebuild_learner`.

**Files** are one safetensors file (:func:`rlcore.saving.save_file`): arrays for theta, the
episode statistics and the learner's own arrays; JSON for the rest. ``config`` is
``{"seed": seed, **config_to_dict(learner.config)}`` with its ``policy`` entry expanded to
``{"name": ..., "config": ...}``, the policy's name and its own constructor arguments (its
sizes); ``state`` holds the counters and the env's and the actions' generator states, so a
run saved between episodes and resumed equals one that never stopped. Loading runs no code
and sizes the policy by the caller's env, never by the file.

A file saved on a vector env holds everything but the sub-envs' episodes in progress, which a
vector env cannot rebuild; the loaded learner starts new ones from
:func:`rlcore.envs.vector.resumed_env_seed`.
"""

from __future__ import annotations

import itertools
import os
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np

from rlcore.configuration import config_from_dict, config_to_dict
from rlcore.envs import env_for_file
from rlcore.envs.vector import vector_env_for_file
from rlcore.policy_search.loop import LoopProgress, PolicySearchLearner, SingleSpaces
from rlcore.policy_search.policies import policy_class
from rlcore.saving import SavedFile, save_file
from rlcore.seeding import generator_from_state
from rlcore.validation import check_integer

__all__ = ["rebuild_learner", "save_learner"]

LearnerT = TypeVar("LearnerT", bound=PolicySearchLearner)


def save_learner(
    learner: PolicySearchLearner,
    path: str | os.PathLike[str],
    arrays: dict[str, np.ndarray],
    state: dict[str, Any],
) -> None:
    """Write ``learner`` (theta, statistics, generators) with its own ``arrays`` and ``state``."""
    policy = learner.policy
    name = learner.policy_name
    if name is None or not hasattr(policy, "config"):
        raise ValueError(f"cannot save a learner whose policy {policy!r} is not registered")
    progress = learner.progress
    config = {"seed": learner.seed, **config_to_dict(learner.config)}
    common = {
        "parameters": np.asarray(policy.parameters, dtype=np.float64),
        "episode_returns": np.asarray(progress.returns, dtype=np.float64),
        "episode_lengths": np.asarray(progress.lengths, dtype=np.int64),
    }
    streams = learner.stream_states()
    loop_state = {
        "policy": {"name": name, "config": policy.config()},  # the policy built, and its sizes
        "num_timesteps": progress.steps,
        "overshoot": progress.overshoot,
        "env_seeded": progress.env_seeded,
        **streams,
    }
    if learner.vector:
        assert learner.autoreset_mode is not None
        loop_state["vector"] = {
            "num_envs": learner.num_envs,
            "autoreset_mode": learner.autoreset_mode.value,
            "episode_overshoot": progress.episode_overshoot,
        }
    save_file(path, {**common, **arrays}, learner=type(learner).__name__, config=config,
              state={**loop_state, **state}, env=learner.env)


#: Configuration keys that size a policy: a saved policy must have the env's.
_SIZES = ("num_states", "num_actions", "observation_size", "action_size", "one_hot")


def _saved_policy(name: str, config: dict[str, Any], env: Any, parameters: np.ndarray) -> Any:
    """The policy ``name`` rebuilt from a file's ``config``, checked against ``env`` first."""
    cls = policy_class(name)
    sized = cls.for_env(env).config()  # sized by the caller's env, never by the file
    for key in _SIZES:
        if key in config and config[key] != sized.get(key):
            raise ValueError(f"the saved {name} policy has {key}={config[key]!r}; the env needs "
                             f"{sized.get(key)!r}")
    if "hidden_sizes" in config:
        sizes = [sized["observation_size"], *config["hidden_sizes"], sized["num_actions"]]
        needed = sum(a * b + b for a, b in itertools.pairwise(int(n) for n in sizes))
        if needed != parameters.size:
            raise ValueError(f"the saved {name} policy needs {needed} parameters; the file holds "
                             f"{parameters.size}")
    policy = cls(**config)
    policy.parameters = parameters
    return policy


def _saved_progress(saved: SavedFile) -> LoopProgress:
    returns = saved.array("episode_returns", kind="f")
    lengths = saved.array("episode_lengths", shape=returns.shape, kind="iu")
    state = saved.state
    progress = LoopProgress(
        steps=check_integer(state["num_timesteps"], "num_timesteps", minimum=0),
        returns=[float(value) for value in returns],
        lengths=[int(value) for value in lengths],
        overshoot=check_integer(state["overshoot"], "overshoot", minimum=0),
    )
    if not isinstance(state["env_seeded"], bool):
        raise ValueError(f"env_seeded must be True or False; got {state['env_seeded']!r}")
    progress.env_seeded = state["env_seeded"]
    return progress


def rebuild_learner(
    cls: type[LearnerT], saved: SavedFile, env: gym.Env[Any, Any] | None
) -> LearnerT:
    """The learner of a file :func:`save_learner` wrote, with its loop and generators restored.

    Call it inside ``with saved.reading():``; the learner's own state is the caller's to
    restore. Without ``env``, the file's registered env id is made. The policy is sized by
    the env: a file whose policy has other sizes, or other parameters than it declares, is
    refused before the policy is built.
    """
    vector = "vector" in saved.state or isinstance(env, gym.vector.VectorEnv)
    env = vector_env_for_file(saved, env) if vector else env_for_file(saved, env)
    settings = dict(saved.config)
    seed = settings.pop("seed")
    described = saved.state["policy"]
    parameters = saved.array("parameters", kind="f")
    spaces = SingleSpaces(env) if vector else env
    policy = _saved_policy(described["name"], described["config"], spaces, parameters)
    config = config_from_dict(cls.config_class, settings, owner=cls.__name__)
    learner = cls(env, policy, seed=seed, config=config)
    learner.config = config  # as saved (a policy named "auto" stays "auto")
    learner.progress = _saved_progress(saved)
    if vector:
        _check_vector_state(learner, saved.state["vector"])
    elif learner.progress.env_seeded:
        env.unwrapped.np_random = generator_from_state(saved.state["env_rng"])
    learner.action_rng = generator_from_state(saved.state["action_rng"])
    return learner


def _check_vector_state(learner: PolicySearchLearner, vector: dict[str, Any]) -> None:
    assert learner.autoreset_mode is not None
    if vector["autoreset_mode"] != learner.autoreset_mode.value:
        raise ValueError(
            f"it was saved with a vector env in autoreset mode {vector['autoreset_mode']}; "
            f"the given one is {learner.autoreset_mode.value}"
        )
    learner.progress.episode_overshoot = check_integer(
        vector["episode_overshoot"], "episode_overshoot", minimum=0
    )
