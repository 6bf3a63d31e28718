"""The deep learners' loop: act -> env.step -> update (store, train, sync), resumable mid-episode.

One loop for DQN and FittedQ, reading and writing only their public state: the
:class:`EpisodeProgress` each keeps as ``learner.progress``, its ``num_timesteps``, and its
``act`` and ``update`` (:class:`LoopLearner`). Every interval of a learner (training rounds,
target syncs, schedules) counts its global step, never the call's, and an episode cut by a
step budget goes on in the next call, so ``learn(a); learn(b)`` equals ``learn(a + b)``.

The env is seeded by the one rule of :mod:`rlcore.budget`: its first reset gets
``env_seed(learner.seed)``, every later one continues the env's own generator. Before each
later reset the loop notes that generator's state, and it records the actions of the
episode in progress, so a checkpoint taken mid-episode rebuilds the env exactly: reset it
from that state (or the seed, for the first episode) and retake the actions
(:func:`progress_from_dict`). This needs an env whose randomness is its ``np_random``, as
Gymnasium's own envs are.

**Vector envs.** :func:`run_vector_loop` runs a learner on a ``gymnasium.vector.VectorEnv``
of n sub-envs (:class:`VectorLoopLearner`: ``act_batch`` and ``update_batch``), its state a
:class:`VectorProgress`. :func:`step_vector_env` sorts each vector step out by the env's
autoreset mode (NEXT_STEP, SAME_STEP, DISABLED), so that no transition joins one episode's
last observation to the next one's first. The first reset gets ``env_seed(learner.seed)``;
the steps count over all sub-envs, and a call stops at the first vector step that reaches
its budget, the steps past it counting toward the next call's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints, EpisodeRecord
from rlcore.envs.vector import (
    VectorTransitions,
    autoreset_mode,
    resumed_env_seed,
    step_vector_env,
)
from rlcore.seeding import env_seed, generator_from_state, generator_state
from rlcore.validation import check_discrete

__all__ = [
    "EpisodeProgress",
    "LoopLearner",
    "VectorLoopLearner",
    "VectorProgress",
    "VectorTransitions",
    "autoreset_mode",
    "greedy_policy",
    "progress_from_dict",
    "progress_to_dict",
    "resumed_env_seed",
    "run_loop",
    "run_vector_loop",
    "step_vector_env",
]


@dataclass
class EpisodeProgress(EpisodeRecord):
    """Where the loop stands: the episode in progress (if any) and the finished ones."""

    observation: Any = None
    """The observation of the episode in progress; None between episodes."""
    actions: list[Any] = field(default_factory=list)
    """The actions taken so far in the episode in progress (a checkpoint retakes them)."""
    episode_return: float = 0.0
    """The undiscounted reward of the episode in progress so far."""
    env_seeded: bool = False
    """Whether the env has had its first reset, seeded with ``env_seed(learner.seed)``."""
    start_rng: dict[str, Any] | None = None
    """The env generator's state just before this episode's reset (None: the first episode)."""


class LoopLearner(Protocol):
    """What :func:`run_loop` and the checkpoints need of a learner."""

    env: gym.Env[Any, Any]
    seed: int
    num_timesteps: int
    progress: EpisodeProgress

    def act(self, observation: Any) -> Any:
        """The action taken while learning."""

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step (counts it in ``num_timesteps``)."""


def greedy_policy(learner: Any, space: Any) -> np.ndarray:
    """``[learner.predict(s) for every state s]`` of a Discrete observation space: (S,)."""
    if not isinstance(space, gym.spaces.Discrete):
        raise ValueError(f"policy() needs a Discrete observation space; got {space}")
    start = int(space.start)
    return np.array([learner.predict(start + s) for s in range(int(space.n))], dtype=np.int64)


def begin_episode(learner: LoopLearner) -> Any:
    """Reset the env by the one seeding rule, noting where its generator stood; clear the record."""
    progress, env = learner.progress, learner.env
    if progress.env_seeded:
        progress.start_rng = generator_state(env.unwrapped.np_random)
        observation, _ = env.reset()
    else:
        progress.start_rng = None
        observation, _ = env.reset(seed=env_seed(learner.seed))
        progress.env_seeded = True
    progress.observation = observation
    progress.actions = []
    progress.episode_return = 0.0
    return observation


def run_loop(
    learner: LoopLearner,
    budget: Budget,
    callback: Callable[[Any], bool | None] | None,
    show_progress: bool,
) -> None:
    """Run ``learner`` for ``budget``: steps and/or finished episodes, whichever ends first.

    ``callback(learner)`` is called before the first step and at the points
    :class:`~rlcore.budget.CallbackPoints` names (once per step at most); False stops here.
    """
    progress = learner.progress
    step_goal = None if budget.total_steps is None else learner.num_timesteps + budget.total_steps
    episode_goal = None if budget.episodes is None else len(progress.returns) + budget.episodes
    points = None if callback is None else CallbackPoints(callback)
    if callback is not None and callback(learner) is False:
        return
    env, act, update = learner.env, learner.act, learner.update
    bar = tqdm(total=budget.total_steps, unit="step", disable=not show_progress)
    try:
        while (step_goal is None or learner.num_timesteps < step_goal) and (
            episode_goal is None or len(progress.returns) < episode_goal
        ):
            observation = progress.observation
            if observation is None:
                observation = begin_episode(learner)
            action = act(observation)
            next_observation, env_reward, terminated, truncated, _ = env.step(action)
            reward = float(env_reward)
            progress.actions.append(action)
            progress.episode_return += reward
            update(observation, action, reward, next_observation, bool(terminated))
            ended = bool(terminated or truncated)
            if ended:
                progress.returns.append(progress.episode_return)
                progress.lengths.append(len(progress.actions))
                progress.observation = None
            else:
                progress.observation = next_observation
            if show_progress:
                bar.update(1)
            if (
                points is not None
                and (
                    points.at_step(learner.num_timesteps)
                    or (ended and points.at_episode(len(progress.returns)))
                )
                and callback(learner) is False  # type: ignore[misc]
            ):
                break
    finally:
        bar.close()


def progress_to_dict(
    learner: LoopLearner, actions: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The loop's part of a checkpoint: arrays and JSON metadata.

    The arrays are the episode in progress's ``actions`` (as the caller lays them out) and
    the learning curve; the metadata says where the episode stands and holds the env
    generator's state now and just before the episode's reset.
    """
    progress, env = learner.progress, learner.env
    arrays = {
        "episode/actions": actions,
        "history/returns": np.asarray(progress.returns, dtype=np.float64),
        "history/lengths": np.asarray(progress.lengths, dtype=np.int64),
    }
    metadata = {
        "in_progress": progress.observation is not None,
        "return": progress.episode_return,
        "env_seeded": progress.env_seeded,
        "start_rng": progress.start_rng,
        "env_rng": generator_state(env.unwrapped.np_random) if progress.env_seeded else None,
    }
    return arrays, metadata


def _saved_actions(learner: LoopLearner, saved: np.ndarray) -> list[Any]:
    """The saved actions of the episode in progress, each checked against the action space."""
    space = learner.env.action_space
    if isinstance(space, gym.spaces.Discrete):
        if saved.dtype.kind not in "iu":
            raise ValueError(f"the saved actions have dtype {saved.dtype}; expected integers")
        return [check_discrete(int(action), space, "saved action") for action in saved]
    actions = [np.asarray(action, dtype=space.dtype) for action in saved]
    for action in actions:
        if not space.contains(action):
            raise ValueError(f"saved action {action!r} is outside the action space {space}")
    return actions


def progress_from_dict(
    learner: LoopLearner, arrays: dict[str, np.ndarray], metadata: dict[str, Any]
) -> EpisodeProgress:
    """Undo :func:`progress_to_dict` on ``learner.env``: the curve, and the episode rebuilt.

    An episode in progress is rebuilt by resetting the env as its reset did (from the saved
    generator state, or with the seed for the first episode) and retaking its actions;
    then the env's generator is put where the saved run's stood.
    """
    env = learner.env
    returns = [float(x) for x in arrays["history/returns"]]
    lengths = [int(x) for x in arrays["history/lengths"]]
    if len(returns) != len(lengths):
        raise ValueError("the saved learning curve's returns and lengths differ in length")
    progress = EpisodeProgress(
        env_seeded=bool(metadata["env_seeded"]), returns=returns, lengths=lengths
    )
    if metadata["in_progress"]:
        if not progress.env_seeded:
            raise ValueError("it has an episode in progress but its env was never reset")
        actions = _saved_actions(learner, arrays["episode/actions"])
        start = metadata["start_rng"]
        if start is None:
            observation, _ = env.reset(seed=env_seed(learner.seed))
        else:
            env.unwrapped.np_random = generator_from_state(start)
            observation, _ = env.reset()
        for action in actions:
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise ValueError("the env ended while retaking a saved episode's actions")
        progress.observation, progress.actions = observation, actions
        progress.episode_return = float(metadata["return"])
        progress.start_rng = None if start is None else dict(start)
    if metadata["env_rng"] is not None:
        env.unwrapped.np_random = generator_from_state(metadata["env_rng"])
    return progress


# -- vector envs ------------------------------------------------------------------------------
@dataclass
class VectorProgress(EpisodeRecord):
    """Where the vector loop stands: each sub-env's episode in progress and the finished ones.

    ``returns`` and ``lengths`` hold every finished episode of every sub-env, in the order
    they finished (within one vector step, in sub-env order).
    """

    num_envs: int = 1
    """n, the sub-envs of the vector env."""
    observations: np.ndarray | None = None
    """The current observation of each sub-env, (n, *observation_shape); None before a reset."""
    resetting: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """(n,) bool: the sub-envs whose next step is an autoreset (NEXT_STEP mode), no transition."""
    episode_returns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(n,) the undiscounted reward of each sub-env's episode in progress so far."""
    episode_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """(n,) the steps of each sub-env's episode in progress so far."""
    env_seeded: bool = False
    """Whether the vector env has had its first reset, seeded with ``env_seed(learner.seed)``."""
    overshoot: int = 0
    """Steps the last call ran past its step budget; they count toward the next call's."""
    episode_overshoot: int = 0
    """Episodes the last call finished past its episode budget; likewise."""

    def __post_init__(self) -> None:
        n = self.num_envs
        if self.resetting.size != n:
            self.resetting = np.zeros(n, dtype=bool)
        if self.episode_returns.size != n:
            self.episode_returns = np.zeros(n)
        if self.episode_lengths.size != n:
            self.episode_lengths = np.zeros(n, dtype=np.int64)

    def book(self, rewards: np.ndarray, stepped: np.ndarray, ended: np.ndarray) -> int:
        """Add one vector step's rewards; record the episodes that ended; return how many."""
        self.episode_returns[stepped] += rewards[stepped]
        self.episode_lengths[stepped] += 1
        finished = np.flatnonzero(ended)
        for index in finished:
            self.returns.append(float(self.episode_returns[index]))
            self.lengths.append(int(self.episode_lengths[index]))
        self.episode_returns[finished] = 0.0
        self.episode_lengths[finished] = 0
        return int(finished.size)


class VectorLoopLearner(Protocol):
    """What :func:`run_vector_loop` needs of a learner on a vector env."""

    env: Any
    seed: int
    num_timesteps: int
    autoreset_mode: AutoresetMode
    progress: VectorProgress

    def act_batch(self, observations: np.ndarray, live: np.ndarray) -> np.ndarray:
        """The actions of every sub-env (those not ``live`` are ignored by the env)."""

    def update_batch(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_observations: np.ndarray,
        terminated: np.ndarray,
        stepped: np.ndarray,
    ) -> dict[str, float]:
        """Learn from the transitions of one vector step (counts them in ``num_timesteps``)."""


def begin_vector(learner: VectorLoopLearner) -> np.ndarray:
    """Reset the vector env: with ``env_seed(seed)`` first, a :func:`resumed_env_seed` after a load.

    Gymnasium's vector envs seed sub-env i with that seed + i.
    """
    progress = learner.progress
    seed = (
        resumed_env_seed(learner.seed, learner.num_timesteps)
        if progress.env_seeded
        else env_seed(learner.seed)
    )
    observations, _ = learner.env.reset(seed=seed)
    progress.env_seeded = True
    progress.observations = np.array(observations, copy=True)
    progress.resetting[:] = False
    progress.episode_returns[:] = 0.0
    progress.episode_lengths[:] = 0
    return progress.observations


def _episode_point(points: CallbackPoints, old: int, new: int) -> bool:
    every = points.every_episodes
    return every is not None and new // every > old // every


def run_vector_loop(
    learner: VectorLoopLearner,
    budget: Budget,
    callback: Callable[[Any], bool | None] | None,
    show_progress: bool,
) -> None:
    """Run ``learner`` on its vector env for ``budget`` (steps over all sub-envs, episodes).

    A vector step takes up to n environment steps at once, so the call stops at the first
    vector step that reaches the budget; the steps (episodes) it ran past count toward the
    next call's budget, so ``learn(a); learn(b)`` runs what ``learn(a + b)`` runs.
    ``callback(learner)`` runs before the first step and once after every vector step that
    crosses one or more of its points; False stops there.
    """
    progress, mode, env = learner.progress, learner.autoreset_mode, learner.env
    step_goal = None
    if budget.total_steps is not None:
        step_goal = learner.num_timesteps - progress.overshoot + budget.total_steps
    episode_goal = None
    if budget.episodes is not None:
        episode_goal = len(progress.returns) - progress.episode_overshoot + budget.episodes
    points = None if callback is None else CallbackPoints(callback)
    stopped = callback is not None and callback(learner) is False
    with tqdm(total=budget.total_steps, unit="step", disable=not show_progress) as bar:
        while not stopped and (step_goal is None or learner.num_timesteps < step_goal) and (
            episode_goal is None or len(progress.returns) < episode_goal
        ):
            observations = progress.observations
            if observations is None:
                observations = begin_vector(learner)
            old_steps, old_episodes = learner.num_timesteps, len(progress.returns)
            actions = learner.act_batch(observations, ~progress.resetting)
            step = step_vector_env(env, mode, progress.resetting, actions)
            learner.update_batch(observations, actions, step.rewards, step.next_observations,
                                 step.terminated, step.stepped)
            progress.book(step.rewards, step.stepped, step.ended)
            progress.observations, progress.resetting = step.observations, step.resetting
            bar.update(learner.num_timesteps - old_steps)
            if points is not None and (
                points.crossed(old_steps, learner.num_timesteps)
                or _episode_point(points, old_episodes, len(progress.returns))
            ):
                stopped = callback(learner) is False  # type: ignore[misc]
    progress.overshoot = 0 if step_goal is None else max(0, learner.num_timesteps - step_goal)
    progress.episode_overshoot = (
        0 if episode_goal is None else max(0, len(progress.returns) - episode_goal)
    )
