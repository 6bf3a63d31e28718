"""Gymnasium vector envs as rlcore's learners step them: the autoreset modes sorted out.

One vector step of n sub-envs gives, by the env's autoreset mode
(``env.metadata["autoreset_mode"]``), which sub-envs made a real transition, the true last
observation of each ended episode, and where each sub-env stands now
(:func:`step_vector_env`). DQN's loop (:mod:`rlcore.deep.loop`) and the policy-search loop
(:mod:`rlcore.policy_search.loop`) both step vector envs through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from rlcore.saving import SavedFile
from rlcore.seeding import env_seed, spawn_seeds

__all__ = [
    "VectorTransitions",
    "autoreset_mode",
    "resumed_env_seed",
    "step_vector_env",
    "vector_env_for_file",
]


@dataclass(frozen=True)
class VectorTransitions:
    """One vector step, sorted out: which sub-envs made a transition, and its s' and flags."""

    stepped: np.ndarray
    """(n,) bool: the sub-envs that took a real step (not an autoreset)."""
    rewards: np.ndarray
    """(n,) float64."""
    next_observations: np.ndarray
    """(n, ...) s' of each transition: the true final observation where an episode ended."""
    terminated: np.ndarray
    """(n,) bool (only where ``stepped``)."""
    ended: np.ndarray
    """(n,) bool: the sub-envs whose episode ended (terminated or truncated) at this step."""
    observations: np.ndarray
    """(n, ...) where each sub-env stands now: the first observation of a new episode for a
    sub-env reset in this step (SAME_STEP, DISABLED), else s'."""
    resetting: np.ndarray
    """(n,) bool: the sub-envs the next step resets (NEXT_STEP: those that ended; else none)."""


def autoreset_mode(env: Any, learner: str) -> AutoresetMode:
    """The autoreset mode of a Gymnasium vector env (``metadata["autoreset_mode"]``), or raise.

    All three modes of Gymnasium 1.x are handled (see :func:`step_vector_env`); an env that
    does not say its mode is refused, since a wrong guess would silently join the last
    observation of one episode to the first of the next.
    """
    if not isinstance(env, gym.vector.VectorEnv):
        raise ValueError(
            f"{learner} needs a gymnasium.Env or gymnasium.vector.VectorEnv; got {env!r}"
        )
    mode = env.metadata.get("autoreset_mode")
    if mode is None:
        raise ValueError(
            f"{learner} needs the vector env {env!r} to say its autoreset mode in "
            "metadata['autoreset_mode'] (a gymnasium.vector.AutoresetMode)"
        )
    try:
        return AutoresetMode(mode)
    except ValueError:
        raise ValueError(
            "the vector env's metadata['autoreset_mode'] must be a "
            f"gymnasium.vector.AutoresetMode; got {mode!r}"
        ) from None


def step_vector_env(
    env: Any, mode: AutoresetMode, resetting: np.ndarray, actions: np.ndarray
) -> VectorTransitions:
    """Step every sub-env once and sort the result out by the env's autoreset mode.

    - NEXT_STEP (Gymnasium's default): a sub-env whose episode ended at the previous step is
      reset by this one (its action ignored); that step is no transition and is not stored.
    - SAME_STEP: an ended sub-env is reset in the same step; the true s' is
      ``info["final_obs"][i]``.
    - DISABLED: the loop resets the ended sub-envs itself, through
      ``env.reset(options={"reset_mask": ended})`` (their generators continue).
    """
    observations, rewards, terminated, truncated, info = env.step(actions)
    observations = np.array(observations, copy=True)
    rewards = np.asarray(rewards, dtype=np.float64)
    terminated, truncated = np.asarray(terminated, bool), np.asarray(truncated, bool)
    stepped = ~resetting if mode == AutoresetMode.NEXT_STEP else np.ones_like(terminated)
    if mode == AutoresetMode.NEXT_STEP and bool((terminated | truncated)[~stepped].any()):
        raise ValueError("the vector env ended an episode at an autoreset step: is it NEXT_STEP?")
    ended = stepped & (terminated | truncated)
    next_observations, now = observations, observations
    if mode == AutoresetMode.SAME_STEP and ended.any():
        final, has_final = info.get("final_obs"), info.get("_final_obs")
        if final is None or has_final is None or not bool(np.all(has_final[ended])):
            raise ValueError(
                "a SAME_STEP vector env must give the last observation of an ended episode "
                "in info['final_obs']; it did not"
            )
        next_observations = observations.copy()
        for index in np.flatnonzero(ended):
            next_observations[index] = final[index]
    elif mode == AutoresetMode.DISABLED and ended.any():
        first, _ = env.reset(options={"reset_mask": ended.copy()})
        now = observations.copy()
        now[ended] = np.asarray(first)[ended]
    after = ended.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros_like(ended)
    return VectorTransitions(
        stepped, rewards, next_observations, terminated & stepped, ended, now, after
    )


def resumed_env_seed(seed: int, steps: int) -> int:
    """The seed of a vector env's reset after a checkpoint: a child of (env_seed(seed), steps).

    A loaded vector learner cannot rebuild its sub-envs' episodes in progress, so it starts
    new ones from this seed: a function of the learner's seed and step count alone.
    """
    return spawn_seeds(np.random.SeedSequence(env_seed(seed), spawn_key=(steps,)), 1)[0]


def vector_env_for_file(saved: SavedFile, env: Any) -> Any:
    """The vector env to load ``saved`` into: it must be one, of the saved number of sub-envs."""
    vector = saved.state.get("vector")
    if vector is None:
        raise saved.error(
            "it was saved with a single env, whose episode in progress a vector env cannot "
            "continue; load it with a gymnasium.Env"
        )
    num_envs = vector.get("num_envs") if isinstance(vector, dict) else None
    if not isinstance(env, gym.vector.VectorEnv):
        raise saved.error(
            f"it was saved with a vector env of {num_envs} sub-envs; pass env= a "
            f"gymnasium.vector.VectorEnv of {num_envs} (e.g. gymnasium.make_vec(id, "
            f"num_envs={num_envs})); got {env!r}"
        )
    if env.num_envs != num_envs:
        raise saved.error(
            f"it was saved with a vector env of {num_envs} sub-envs; the given one has "
            f"{env.num_envs} (the training intervals are counted in vector steps of n)"
        )
    saved.check_spaces(env)
    return env
