"""What both policy-search learners share: the whole-episode loop, acting, and their files.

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

**Files** are one safetensors file (:func:`rlcore.saving.save_file`): arrays for theta, the
episode statistics and the learner's own arrays; JSON for the rest. ``config`` is
``{"seed": seed, **config_to_dict(learner.config)}`` with its ``policy`` entry expanded to
``{"name": ..., "config": ...}``, the policy's name and its own constructor arguments (its
sizes); ``state`` holds the counters and the env's and the actions' generator states, so a
run saved between episodes and resumed equals one that never stopped. Loading runs no code
and sizes the policy by the caller's env, never by the file.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar

import gymnasium as gym
import numpy as np
from scipy.signal import lfilter
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints, EpisodeRecord, RecordsEpisodes
from rlcore.configuration import build_config, config_from_dict, config_to_dict
from rlcore.envs import env_for_file
from rlcore.policy_search.policies import POLICIES, make_policy, policy_class
from rlcore.saving import SavedFile, save_file
from rlcore.seeding import (
    env_seed,
    generator_from_state,
    generator_state,
    make_rng,
    spawn_seeds,
)
from rlcore.validation import check_env, check_integer, check_seed

__all__ = [
    "ACTION_CHILD",
    "POLICY_CHILD",
    "EpisodeLearner",
    "LoopProgress",
    "PolicySearchLearner",
    "discounted_returns",
    "rebuild_learner",
    "run_episodes",
    "save_learner",
]

Callback = Callable[[Any], Any]
LearnerT = TypeVar("LearnerT", bound="PolicySearchLearner")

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
    env_seeded: bool = False
    """Whether the env had its first reset, the one seeded with ``env_seed(seed)``."""

    @property
    def episodes(self) -> int:
        """Episodes finished in all calls."""
        return len(self.returns)

    def record(self, episode_return: float, length: int) -> None:
        """Book one finished episode."""
        self.returns.append(float(episode_return))
        self.lengths.append(int(length))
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


class PolicySearchLearner(RecordsEpisodes):
    """Acting, seeding and the episode statistics that both policy-search learners share.

    A subclass names its configuration class (``config_class``) and gives ``run_episode``,
    ``learn``, ``save`` and ``load``.
    """

    progress: LoopProgress
    """Where the loop stands (public; the checkpoint saves it)."""

    algorithm: ClassVar[str] = ""
    auto_policy: ClassVar[str] = "linear_softmax"  # what policy="auto" means for Box observations
    config_class: ClassVar[type[Any]]
    config: Any

    def __init__(
        self,
        env: gym.Env[Any, Any],
        policy: Any = None,
        *,
        seed: int = 0,
        config: Any = None,
        **settings: Any,
    ) -> None:
        name = type(self).__name__
        self.seed = check_seed(seed)
        self.env = check_env(env, name)
        config = build_config(self.config_class, config, settings, name)
        streams = spawn_seeds(self.seed, ACTION_CHILD + 1)
        self.policy = make_policy(
            config.policy if policy is None else policy, env, seed=streams[POLICY_CHILD],
            auto=self.auto_policy,
        )
        registered = getattr(self.policy, "name", None)
        if policy is not None and registered in POLICIES:  # a policy given outside the config
            config = dataclasses.replace(config, policy=registered)
        self.config = config
        self.action_rng = make_rng(streams[ACTION_CHILD])
        self.progress = LoopProgress()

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
        space = self.env.action_space
        if isinstance(space, gym.spaces.Box):
            return np.clip(action, space.low, space.high).astype(space.dtype)
        return int(action)

    def reset_env(self) -> Any:
        """Start an episode: the env's first reset is seeded with ``env_seed(seed)``."""
        progress = self.progress
        observation, _ = self.env.reset(seed=None if progress.env_seeded else env_seed(self.seed))
        progress.env_seeded = True
        return observation

    def stream_states(self) -> dict[str, Any]:
        """The env's and the actions' generator states (JSON), to come back to them."""
        env_rng = self.env.unwrapped.np_random if self.progress.env_seeded else None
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


# -- files ----------------------------------------------------------------------------------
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
    env = env_for_file(saved, env)
    settings = dict(saved.config)
    seed = settings.pop("seed")
    described = saved.state["policy"]
    parameters = saved.array("parameters", kind="f")
    policy = _saved_policy(described["name"], described["config"], env, parameters)
    config = config_from_dict(cls.config_class, settings, owner=cls.__name__)
    learner = cls(env, policy, seed=seed, config=config)
    learner.config = config  # as saved (a policy named "auto" stays "auto")
    learner.progress = _saved_progress(saved)
    if learner.progress.env_seeded:
        env.unwrapped.np_random = generator_from_state(saved.state["env_rng"])
    learner.action_rng = generator_from_state(saved.state["action_rng"])
    return learner
