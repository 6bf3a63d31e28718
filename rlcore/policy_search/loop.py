"""What both policy-search learners share: the whole-episode loop and acting.

Their files are :mod:`rlcore.policy_search.checkpoint`'s.

**The loop** (:func:`run_episodes`) keeps the learn contract of :mod:`rlcore.budget` for
learners that learn from whole episodes: it runs whole episodes and stops at the first
episode end at or after the call's step budget (or when ``episodes`` more have finished);
the steps run past a step budget count toward the next call's step budget
(:attr:`LoopProgress.overshoot`), so ``learn(a); learn(b)`` runs exactly the episodes
``learn(a + b)`` runs. ``callback(learner)`` is called before the first episode of a call
and at the end of every episode in which one of its :class:`~rlcore.budget.CallbackPoints`
was reached; returning False stops the call there. Its state is public (the learner's
``progress``, a :class:`LoopProgress`) and what it needs of a learner is the
:class:`EpisodeLearner` protocol.

**Randomness.** The env is seeded once, at its first reset, with
:func:`rlcore.seeding.env_seed` of the learner's seed; every later reset continues the env's
own generator. The learner's other streams are other children of
``spawn_seeds(seed, ...)``: child :data:`POLICY_CHILD` draws the policy's initial
parameters (the MLP's), child :data:`ACTION_CHILD` the actions (``action_rng``).

**Vector envs** (learners whose ``accepts_vector_env`` is True: REINFORCE). On a
``gymnasium.vector.VectorEnv`` of n sub-envs :func:`run_vector_episodes` steps all of them
at once, each sub-env's episode its own trajectory; ``num_timesteps`` counts the steps of
every sub-env as they are taken, and the call stops at the first vector step at or after
the step budget in which an episode ends (the whole-episode rule, which with n = 1 is the
single env's loop step for step). Autoresets are sorted out by :func:`step_vector_env`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from scipy.signal import lfilter
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints, EpisodeRecord, RecordsEpisodes
from rlcore.configuration import build_config
from rlcore.envs.vector import (
    autoreset_mode,
    resumed_env_seed,
    step_vector_env,
)
from rlcore.policy_search.policies import POLICIES, make_policy
from rlcore.seeding import (
    env_seed,
    generator_from_state,
    generator_state,
    make_rng,
    spawn_seeds,
)
from rlcore.validation import check_env, check_seed

__all__ = [
    "ACTION_CHILD",
    "POLICY_CHILD",
    "EpisodeLearner",
    "LoopProgress",
    "PolicySearchLearner",
    "VectorEpisodeLearner",
    "VectorRun",
    "autoreset_mode",
    "begin_vector",
    "discounted_returns",
    "resumed_env_seed",
    "run_episodes",
    "run_vector_episodes",
    "step_vector_env",
]

Callback = Callable[[Any], Any]

#: The children of ``spawn_seeds(seed, 3)`` a learner draws from (child 1 seeds the env).
POLICY_CHILD, ACTION_CHILD = 0, 2


def discounted_returns(rewards: Any, gamma: float) -> np.ndarray:
    """Reward-to-go G_t = sum_{k >= t} gamma^(k - t) r_k, shape (T,).

    >>> discounted_returns([1.0, 1.0, 1.0], 0.5).tolist()
    [1.75, 1.5, 1.0]
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.size == 0:
        return rewards
    return lfilter([1.0], [1.0, -gamma], rewards[::-1])[::-1].copy()


@dataclass
class LoopProgress(EpisodeRecord):
    """Where the whole-episode loop stands: kept on the learner as ``progress``, and saved."""

    steps: int = 0
    """Environment steps run in all calls (the learner's ``num_timesteps``)."""
    overshoot: int = 0
    """Steps the last call ran past its step budget; they count toward the next call's."""
    episode_overshoot: int = 0
    """On a vector env: episodes the last call finished past its episode budget (likewise)."""
    env_seeded: bool = False
    """Whether the env had its first reset, the one seeded with ``env_seed(seed)``."""
    observations: np.ndarray | None = None
    """On a vector env: each sub-env's current observation (n, ...); None before a reset."""
    resetting: np.ndarray | None = None
    """On a vector env: (n,) bool, the sub-envs whose next step is an autoreset (NEXT_STEP)."""

    @property
    def episodes(self) -> int:
        """Episodes finished in all calls."""
        return len(self.returns)

    def record(self, episode_return: float, length: int, *, counted: bool = False) -> None:
        """Book one finished episode (``counted``: its steps are in ``steps`` already)."""
        self.returns.append(float(episode_return))
        self.lengths.append(int(length))
        if not counted:
            self.steps += int(length)


class EpisodeLearner(Protocol):
    """What :func:`run_episodes` needs of a learner."""

    @property
    def progress(self) -> LoopProgress:
        """The loop's state."""

    def run_episode(self) -> None:
        """Run one whole episode, learn from it and book it in ``progress``."""


def run_episodes(
    learner: EpisodeLearner,
    budget: Budget,
    callback: Callback | None = None,
    show_progress: bool = False,
) -> None:
    """Run whole episodes of ``learner`` until ``budget`` is spent (see the module docstring)."""
    progress = learner.progress
    step_goal = None
    if budget.total_steps is not None:
        step_goal = progress.steps - progress.overshoot + budget.total_steps
    episode_goal = None if budget.episodes is None else progress.episodes + budget.episodes
    points = CallbackPoints(callback) if callback is not None else None
    stopped = callback is not None and callback(learner) is False
    with tqdm(total=budget.total_steps, unit="step", disable=not show_progress) as bar:
        while not stopped and (step_goal is None or progress.steps < step_goal) and (
            episode_goal is None or progress.episodes < episode_goal
        ):
            before = progress.steps
            learner.run_episode()
            bar.update(progress.steps - before)
            if points is not None and (
                points.crossed(before, progress.steps) or points.at_episode(progress.episodes)
            ):
                stopped = callback(learner) is False  # type: ignore[misc]
    progress.overshoot = 0 if step_goal is None else max(0, progress.steps - step_goal)


# -- vector envs ----------------------------------------------------------------------------
# The autoreset rules are rlcore.envs.vector's (shared with rlcore.deep.loop).
class SingleSpaces:
    """A vector env's single observation and action spaces, for sizing a policy."""

    def __init__(self, env: Any) -> None:
        self.observation_space = env.single_observation_space
        self.action_space = env.single_action_space


class VectorEpisodeLearner(Protocol):
    """What :func:`run_vector_episodes` needs of a learner on a vector env."""

    env: Any
    seed: int
    autoreset_mode: AutoresetMode | None

    @property
    def progress(self) -> LoopProgress:
        """The loop's state (``steps`` counts every sub-env's steps as they are taken)."""

    def act_batch(self, observations: np.ndarray, live: np.ndarray) -> np.ndarray:
        """The actions of every sub-env (those not ``live`` are ignored by the env)."""

    def env_actions(self, actions: np.ndarray) -> np.ndarray:
        """The actions as the env takes them (clipped into a Box)."""

    def update_batch(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        ended: np.ndarray,
        terminated: np.ndarray,
        stepped: np.ndarray,
    ) -> None:
        """Extend each stepped sub-env's trajectory; learn from the episodes that ended."""


def begin_vector(learner: VectorEpisodeLearner) -> np.ndarray:
    """Reset ``learner``'s vector env (seeded as the module docstring says); its observations."""
    progress = learner.progress
    seed = (
        resumed_env_seed(learner.seed, progress.steps) if progress.env_seeded
        else env_seed(learner.seed)
    )
    observations, _ = learner.env.reset(seed=seed)
    progress.env_seeded = True
    progress.observations = np.array(observations, copy=True)
    progress.resetting = np.zeros(len(progress.observations), dtype=bool)
    return progress.observations


class VectorRun:
    """One learn call of a learner on a vector env: its goals, stopping rule and callback.

    :func:`run_vector_episodes` and :func:`rlcore.policy_search.batched_vector.
    learn_vector_seeds` (K learners in lockstep) both step through it: ``going_on()`` before
    a vector step, ``stepped(old_steps, old_episodes)`` after it, ``finish()`` at the end.
    Creating it calls ``callback(learner)`` once, before the first step.
    """

    def __init__(
        self, learner: VectorEpisodeLearner, budget: Budget, callback: Callback | None
    ) -> None:
        progress = learner.progress
        self.learner, self.callback = learner, callback
        self.step_goal = None
        if budget.total_steps is not None:
            self.step_goal = progress.steps - progress.overshoot + budget.total_steps
        self.episode_goal = None
        if budget.episodes is not None:
            self.episode_goal = progress.episodes - progress.episode_overshoot + budget.episodes
        self.points = CallbackPoints(callback) if callback is not None else None
        self.stopped = callback is not None and callback(learner) is False
        self.at_end, self.due = True, False  # a call starts where the last stopped: an end

    def going_on(self) -> bool:
        """Whether the call takes another vector step."""
        progress, step_goal = self.learner.progress, self.step_goal
        return not self.stopped and not (
            step_goal is not None and progress.steps >= step_goal and self.at_end
        ) and (self.episode_goal is None or progress.episodes < self.episode_goal)

    def stepped(self, old_steps: int, old_episodes: int) -> None:
        """After a vector step from ``old_steps`` and ``old_episodes``: the callback if due."""
        progress = self.learner.progress
        self.at_end = progress.episodes > old_episodes
        points = self.points
        if points is None:
            return
        self.due = self.due or points.crossed(old_steps, progress.steps)
        every = points.every_episodes
        if self.at_end and (self.due or (
            every is not None and progress.episodes // every > old_episodes // every
        )):
            self.due = False
            self.stopped = self.callback(self.learner) is False  # type: ignore[misc]

    def finish(self) -> None:
        """Book how far the call ran past its budgets (the next call counts them)."""
        progress = self.learner.progress
        step_goal, episode_goal = self.step_goal, self.episode_goal
        progress.overshoot = 0 if step_goal is None else max(0, progress.steps - step_goal)
        progress.episode_overshoot = (
            0 if episode_goal is None else max(0, progress.episodes - episode_goal)
        )


def run_vector_episodes(
    learner: VectorEpisodeLearner,
    budget: Budget,
    callback: Callback | None = None,
    show_progress: bool = False,
) -> None:
    """Step ``learner``'s vector env until ``budget`` is spent (see the module docstring).

    The call stops after the first vector step at or after the step budget in which an
    episode ends, or once ``episodes`` more have ended (several may end in one vector step:
    the ones past the budget count toward the next call's). ``callback(learner)`` runs
    before the first step and once at the end of each vector step in which an episode ended
    after one of its points was reached (:class:`VectorRun`).
    """
    progress, mode, env = learner.progress, learner.autoreset_mode, learner.env
    assert mode is not None
    run = VectorRun(learner, budget, callback)
    with tqdm(total=budget.total_steps, unit="step", disable=not show_progress) as bar:
        while run.going_on():
            observations, resetting = progress.observations, progress.resetting
            if observations is None or resetting is None:
                observations = begin_vector(learner)
                resetting = np.zeros(len(observations), dtype=bool)
            old_steps, old_episodes = progress.steps, progress.episodes
            actions = learner.act_batch(observations, ~resetting)
            step = step_vector_env(env, mode, resetting, learner.env_actions(actions))
            learner.update_batch(observations, actions, step.rewards, step.ended,
                                 step.terminated, step.stepped)
            progress.observations, progress.resetting = step.observations, step.resetting
            bar.update(progress.steps - old_steps)
            run.stepped(old_steps, old_episodes)
    run.finish()


class PolicySearchLearner(RecordsEpisodes):
    """Acting, seeding and the episode statistics that both policy-search learners share.

    A subclass names its configuration class (``config_class``) and gives ``run_episode``,
    ``learn``, ``save`` and ``load``.
    """

    progress: LoopProgress
    """Where the loop stands (public; the checkpoint saves it)."""

    algorithm: ClassVar[str] = ""
    auto_policy: ClassVar[str] = "linear_softmax"  # what policy="auto" means for Box observations
    accepts_vector_env: ClassVar[bool] = False  # whether it learns from a gymnasium VectorEnv
    config_class: ClassVar[type[Any]]
    config: Any

    def __init__(
        self,
        env: gym.Env[Any, Any] | gym.vector.VectorEnv[Any, Any, Any],
        policy: Any = None,
        *,
        seed: int = 0,
        config: Any = None,
        **settings: Any,
    ) -> None:
        name = type(self).__name__
        self.seed = check_seed(seed)
        self.vector = isinstance(env, gym.vector.VectorEnv)
        """Whether ``env`` is a vector env of ``num_envs`` sub-envs."""
        if self.vector and not self.accepts_vector_env:
            raise ValueError(f"{name} learns from a gymnasium.Env, not a vector env; got {env!r}")
        given: Any = env
        self.env: Any = given if self.vector else check_env(given, name)
        self.autoreset_mode = autoreset_mode(given, name) if self.vector else None
        self.num_envs = int(given.num_envs) if self.vector else 1
        spaces: Any = SingleSpaces(given) if self.vector else given
        self.spaces = spaces
        """What sizes the policy (and a baseline): the env, or one sub-env's spaces."""
        config = build_config(self.config_class, config, settings, name)
        streams = spawn_seeds(self.seed, ACTION_CHILD + 1)
        self.policy = make_policy(
            config.policy if policy is None else policy, self.spaces, seed=streams[POLICY_CHILD],
            auto=self.auto_policy,
        )
        registered = getattr(self.policy, "name", None)
        if policy is not None and registered in POLICIES:  # a policy given outside the config
            config = dataclasses.replace(config, policy=registered)
        self.config = config
        self.action_rng = make_rng(streams[ACTION_CHILD])
        self.progress = LoopProgress()

    @property
    def action_space(self) -> Any:
        """The action space of one env (a vector env's ``single_action_space``)."""
        return self.env.single_action_space if self.vector else self.env.action_space

    @property
    def observation_space(self) -> Any:
        """The observation space of one env (a vector env's ``single_observation_space``)."""
        return self.env.single_observation_space if self.vector else self.env.observation_space

    @property
    def gamma(self) -> float:
        """The discount (``config.gamma``)."""
        return float(self.config.gamma)

    @property
    def policy_name(self) -> str | None:
        """The registered name of the policy (None for a policy of an unregistered class)."""
        name = getattr(self.policy, "name", None)
        return name if name in POLICIES else None

    @property
    def num_timesteps(self) -> int:
        """Environment steps run in all calls of ``learn``."""
        return self.progress.steps

    # -- acting -----------------------------------------------------------------------------
    def act(self, observation: Any) -> Any:
        """An action sampled from P(. | observation; theta) with ``action_rng``."""
        return self.policy.sample(observation, self.action_rng)

    def predict(self, observation: Any) -> Any:
        """The most probable action under the current theta (clipped for Box actions)."""
        return self.env_action(self.policy.mode(observation))

    def env_action(self, action: Any) -> Any:
        """``action`` as the env takes it: clipped into a Box, an int for Discrete."""
        space = self.action_space
        if isinstance(space, gym.spaces.Box):
            return np.clip(action, space.low, space.high).astype(space.dtype)
        return int(action)

    def env_actions(self, actions: np.ndarray) -> np.ndarray:
        """:meth:`env_action` for a vector env's actions, (n, ...)."""
        space = self.action_space
        if isinstance(space, gym.spaces.Box):
            return np.clip(actions, space.low, space.high).astype(space.dtype)
        return np.asarray(actions, dtype=np.int64)

    def reset_env(self) -> Any:
        """Start an episode: the env's first reset is seeded with ``env_seed(seed)``."""
        progress = self.progress
        observation, _ = self.env.reset(seed=None if progress.env_seeded else env_seed(self.seed))
        progress.env_seeded = True
        return observation

    def stream_states(self) -> dict[str, Any]:
        """The env's and the actions' generator states (JSON), to come back to them.

        A vector env's generators are not read (its episodes in progress are not saved).
        """
        seeded = self.progress.env_seeded and not self.vector
        env_rng = self.env.unwrapped.np_random if seeded else None
        return {
            "env_rng": None if env_rng is None else generator_state(env_rng),
            "action_rng": generator_state(self.action_rng),
        }

    def restore_streams(self, states: dict[str, Any]) -> None:
        """Put the generators back where :meth:`stream_states` found them.

        An env that was not seeded then is seeded again at the next reset.
        """
        if states["env_rng"] is None:
            self.progress.env_seeded = False
        else:
            self.env.unwrapped.np_random = generator_from_state(states["env_rng"])
            self.progress.env_seeded = True
        self.action_rng = generator_from_state(states["action_rng"])

    def __repr__(self) -> str:
        name = self.policy_name or type(self.policy).__name__
        return f"{type(self).__name__}(policy={name!r}, timesteps={self.num_timesteps})"
