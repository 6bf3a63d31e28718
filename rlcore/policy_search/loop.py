"""The machinery both policy-search learners share: acting, the episode loop, checkpoints.

Policy search learns from whole episodes, so ``learn`` runs whole episodes: it stops at the
first episode boundary where the step or episode budget is met (``total_steps`` is a lower
bound on the steps run) or where ``callback(learner)``, called after every episode, returns
False. Every episode starts from ``env.reset(seed=s)`` with s derived from the learner's seed
and the episode's index, so a checkpoint needs no env state: a run saved between episodes
and resumed produces the same result as one that never stopped.

Checkpoints are one safetensors file (:func:`rlcore.saving.save_file`): arrays for theta,
the optimiser and the episode statistics, JSON for the rest; loading runs no code.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
from scipy.signal import lfilter
from tqdm import tqdm

from rlcore.envs import env_for_file
from rlcore.policy_search.policies import make_policy, policy_class
from rlcore.saving import load_file, save_file
from rlcore.seeding import generator_from_state, generator_state, make_rng
from rlcore.validation import check_env

__all__ = [
    "PolicySearchLearner",
    "check_positive",
    "derived_seed",
    "discounted_returns",
]

Callback = Callable[[Any], "bool | None"]
LearnerT = TypeVar("LearnerT", bound="PolicySearchLearner")

ENV_STREAM, ACTION_STREAM = 0, 1  # purposes in derived_seed's key


def derived_seed(seed: int, *key: int) -> int:
    """A seed that depends only on ``seed`` and ``key`` (e.g. (purpose, episode))."""
    sequence = np.random.SeedSequence(seed, spawn_key=tuple(int(k) for k in key))
    return int(sequence.generate_state(1, np.uint32)[0])


def discounted_returns(rewards: Any, gamma: float) -> np.ndarray:
    """Reward-to-go G_t = sum_{k >= t} gamma^(k - t) r_k, shape (T,).

    >>> discounted_returns([1.0, 1.0, 1.0], 0.5).tolist()
    [1.75, 1.5, 1.0]
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.size == 0:
        return rewards
    return lfilter([1.0], [1.0, -gamma], rewards[::-1])[::-1].copy()


def check_positive(value: Any, name: str, *, integer: bool = False) -> Any:
    """``value`` if it is a positive finite number (an int when ``integer``), else ValueError."""
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    if isinstance(value, bool) or not isinstance(value, kinds) or not value > 0:
        kind = "integer" if integer else "finite number"
        raise ValueError(f"{name} must be a positive {kind}; got {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a positive finite number; got {value!r}")
    return int(value) if integer else float(value)


def check_gamma(gamma: Any) -> float:
    """``gamma`` in [0, 1] as a float, else ValueError."""
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)):
        raise ValueError(f"gamma must be a number in [0, 1]; got {gamma!r}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1]; got {gamma!r}")
    return float(gamma)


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


class PolicySearchLearner:
    """Acting, the episode loop and saving; subclasses give ``_episode`` and their state."""

    algorithm: ClassVar[str] = ""
    auto_policy: ClassVar[str] = "linear_softmax"  # what policy="auto" means for Box observations

    def __init__(self, env: gym.Env[Any, Any], policy: Any, *, gamma: float, seed: int) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
        check_env(env, type(self).__name__)
        self.env, self.seed, self.gamma = env, int(seed), check_gamma(gamma)
        self.policy = make_policy(policy, env, seed=self.seed, auto=self.auto_policy)
        self.policy_name: str | None = getattr(self.policy, "name", None)
        self.action_rng = make_rng(derived_seed(self.seed, ACTION_STREAM, 0))
        self.num_timesteps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []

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

    def reset_episode(self, episode: int) -> Any:
        """Reset the env with the seed of ``episode`` and return the first observation."""
        observation, _ = self.env.reset(seed=derived_seed(self.seed, ENV_STREAM, episode))
        return observation

    # -- the loop ---------------------------------------------------------------------------
    def _episode(self) -> None:
        """Run one episode (and learn from it); subclasses implement it."""
        raise NotImplementedError

    def learn(
        self: LearnerT,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callback | None = None,
        progress: bool = False,
    ) -> LearnerT:
        """Run whole episodes until ``total_steps`` more steps or ``episodes`` more episodes.

        ``callback(learner)`` runs after every episode; returning False stops. With neither
        budget, ``callback`` must stop the run.
        """
        if total_steps is None and episodes is None and callback is None:
            raise ValueError("learn needs total_steps, episodes or a callback that stops it")
        stop_step = self.num_timesteps + (
            check_positive(total_steps, "total_steps", integer=True) if total_steps else 0
        )
        stop_episode = len(self.episode_returns) + (
            check_positive(episodes, "episodes", integer=True) if episodes else 0
        )
        start = self.num_timesteps
        with tqdm(total=total_steps, unit="step", disable=not progress) as bar:
            while True:
                if total_steps is not None and self.num_timesteps >= stop_step:
                    break
                if episodes is not None and len(self.episode_returns) >= stop_episode:
                    break
                self._episode()
                bar.update(self.num_timesteps - start - bar.n)
                if callback is not None and callback(self) is False:
                    break
        return self

    def _record(self, undiscounted_return: float, length: int) -> None:
        self.episode_returns.append(float(undiscounted_return))
        self.episode_lengths.append(int(length))
        self.num_timesteps += int(length)

    # -- saving -----------------------------------------------------------------------------
    def hyperparameters(self) -> dict[str, Any]:
        """The constructor's keyword arguments (JSON); subclasses add theirs."""
        return {"gamma": self.gamma, "seed": self.seed}

    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {}

    def _state_metadata(self) -> dict[str, Any]:
        return {}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what ``_state_arrays`` and ``_state_metadata`` saved."""

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write theta, the optimiser, the counters and the statistics, atomically."""
        name = getattr(self.policy, "name", None)
        if name is None or not hasattr(self.policy, "config"):
            raise ValueError(
                f"cannot save a learner whose policy {self.policy!r} is not registered"
            )
        arrays = {
            "parameters": np.asarray(self.policy.parameters, dtype=np.float64),
            "episode_returns": np.asarray(self.episode_returns, dtype=np.float64),
            "episode_lengths": np.asarray(self.episode_lengths, dtype=np.int64),
            **self._state_arrays(),
        }
        policy = {"name": name, "config": self.policy.config()}
        config = {**self.hyperparameters(), "policy": policy}
        state = {
            "num_timesteps": self.num_timesteps,
            "action_rng": generator_state(self.action_rng),
            **self._state_metadata(),
        }
        save_file(path, arrays, learner=type(self).__name__, config=config, state=state,
                  env=self.env)

    @classmethod
    def load(
        cls: type[LearnerT], path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None
    ) -> LearnerT:
        """Rebuild a learner saved by :meth:`save`, ready to go on learning exactly.

        Without ``env``, the file's registered env id is made. The policy is sized by the
        env: a file whose policy has other sizes, or other parameters than it declares, is
        refused before the policy is built.
        """
        saved = load_file(path, learner=cls.__name__)
        env = env_for_file(saved, env)
        with saved.reading():
            hyperparameters = dict(saved.config)
            described = hyperparameters.pop("policy")
            parameters = saved.array("parameters", kind="f")
            policy = _saved_policy(described["name"], described["config"], env, parameters)
            learner = cls(env, policy, **hyperparameters)
            learner.policy_name = described["name"]
            returns = saved.array("episode_returns", kind="f")
            learner.episode_returns = returns.tolist()
            learner.episode_lengths = saved.array(
                "episode_lengths", shape=returns.shape, kind="iu"
            ).tolist()
            learner.num_timesteps = int(saved.state["num_timesteps"])
            learner.action_rng = generator_from_state(saved.state["action_rng"])
            learner._restore(saved.arrays, saved.state)
        return learner

    def __repr__(self) -> str:
        name = self.policy_name or type(self.policy).__name__
        return f"{type(self).__name__}(policy={name!r}, timesteps={self.num_timesteps})"
