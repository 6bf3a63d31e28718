"""The deep learners' configurations: one frozen dataclass each, with Stable-Baselines3's names.

:class:`DQNConfig`'s names and meanings follow SB3's ``DQN`` wherever the concept is the
same, so rl-zoo settings carry over unchanged (``DQNConfig(**zoo_settings)``); in particular
``target_update_interval`` counts environment steps, as in SB3. The defaults are rlcore's
own; docs/deep.md tells how they were chosen. Every schedule (epsilon's decay, the step
size's decay, prioritized replay's beta) is measured over ``horizon`` steps, fixed here, so
no schedule depends on how a budget is split into ``learn`` calls.

>>> DQNConfig(learning_rate=2.3e-3, net_arch=(256, 256)).net_arch
(256, 256)
>>> DQNConfig(gamma=1.5)
Traceback (most recent call last):
...
ValueError: gamma must be a number in [0, 1]; got 1.5

This module imports no torch (``import rlcore.deep.config`` loads only it), so that
experiment files and registries can describe deep learners without torch installed.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym

from rlcore.schedules import Schedule, as_schedule
from rlcore.validation import (
    check_choice,
    check_integer,
    check_number,
    check_probability,
    check_sizes,
)

__all__ = [
    "ARCHITECTURES",
    "LOSS_NAMES",
    "ZOO_CARTPOLE",
    "Architecture",
    "DQNConfig",
    "FittedQConfig",
    "LossName",
    "batch_refusal",
    "step_schedule",
    "vector_schedule",
]

#: A network layout (a row of :data:`rlcore.deep.networks.NETWORKS`).
Architecture = Literal["shared", "per_action", "per_state", "state_action"]
#: A loss (a row of :data:`rlcore.deep.losses.LOSSES`).
LossName = Literal["squared", "huber"]
#: The network layouts, in the order of :data:`rlcore.deep.networks.NETWORKS`.
ARCHITECTURES: tuple[str, ...] = typing.get_args(Architecture)
#: The losses, in the order of :data:`rlcore.deep.losses.LOSSES`.
LOSS_NAMES: tuple[str, ...] = typing.get_args(LossName)


def _check_flags(config: Any, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be True or False; got {value!r}")


@dataclass(frozen=True)
class DQNConfig:
    """DQN's hyperparameters (validated on construction; errors quote the bad value)."""

    architecture: Architecture = "shared"
    """Network layout: shared, per_action, per_state or state_action (Concept 37)."""
    learning_rate: float = 1e-3
    """Adam's step size (SB3: 1e-4; the zoo's CartPole: 2.3e-3)."""
    buffer_size: int = 100_000
    """k, the replay window (SB3: 1,000,000; the zoo's CartPole: 100,000)."""
    learning_starts: int = 1_000
    """Steps of uniformly random actions before the first gradient step (SB3: 100)."""
    batch_size: int = 128
    """n, experiences per gradient step (SB3: 32; zoo: 64)."""
    tau: float = 1.0
    """Target update theta' <- tau theta + (1 - tau) theta'; 1 is a hard copy (SB3: 1)."""
    gamma: float = 0.99
    """The discount (SB3: 0.99)."""
    train_freq: int = 64
    """Train every this many environment steps (SB3: 4; zoo: 256)."""
    gradient_steps: int = 32
    """Gradient steps per training round; -1 means train_freq of them (SB3: 1; zoo: 128)."""
    target_update_interval: int = 64
    """Environment steps between target updates (SB3: 10,000; zoo: 10)."""
    horizon: int = 50_000
    """Steps over which exploration_fraction and the step-size decay to learning_rate_final are
    measured (rlcore train and the experiment runner set it to the run's whole step budget)."""
    exploration_fraction: float = 0.16
    """Share of horizon over which epsilon decays (SB3: 0.1 of the budget; zoo: 0.16)."""
    exploration_initial_eps: float = 1.0
    """Epsilon at step 0 (SB3: 1.0)."""
    exploration_final_eps: float = 0.04
    """Epsilon after the decay (SB3: 0.05; zoo: 0.04)."""
    max_grad_norm: float | None = 10.0
    """Clip the gradient's global L2 norm to this; None turns clipping off (SB3: 10)."""
    net_arch: tuple[int, ...] = (128, 128)
    """Hidden layer sizes of each network (SB3: 64,64; zoo: 256,256)."""
    double: bool = False
    """Double DQN: a* = arg max Q_online(s'), bootstrap on Q_target(s', a*)."""
    loss: LossName = "squared"
    """squared (the chapter's Definition 36) or huber (SB3's smooth L1)."""
    learning_rate_final: float | None = 0.0
    """The step size decays linearly to this over horizon steps (None: constant)."""
    check_finite: bool = True
    """Raise, naming the step, when a loss, Q-value or target is NaN or infinite."""
    prioritized_replay: bool = False
    """Proportional prioritized replay (Schaul et al., 2016): sample rows with P(i) ~ p_i^alpha,
    p_i = |TD error| + eps, and weight the loss by the importance-sampling weights."""
    prioritized_replay_alpha: float = 0.6
    """alpha in [0, 1], how strongly priorities skew sampling; 0 is uniform (the paper: 0.6)."""
    prioritized_replay_beta0: float = 0.4
    """beta at step 0 in [0, 1], annealed linearly to 1 over horizon steps (the paper: 0.4)."""
    prioritized_replay_eps: float = 1e-6
    """eps > 0 added to |TD error| so that every row can be drawn (OpenAI Baselines: 1e-6)."""

    def __post_init__(self) -> None:
        check_choice(self.architecture, "architecture", ARCHITECTURES)
        check_choice(self.loss, "loss", LOSS_NAMES)
        check_number(self.learning_rate, "learning_rate", low=0.0)
        if self.learning_rate_final is not None:
            check_number(self.learning_rate_final, "learning_rate_final", low=0.0)
        for name in ("buffer_size", "batch_size", "train_freq", "target_update_interval",
                     "horizon"):
            check_integer(getattr(self, name), name, minimum=1)
        check_integer(self.learning_starts, "learning_starts", minimum=0)
        if check_integer(self.gradient_steps, "gradient_steps", minimum=-1) == 0:
            raise ValueError("gradient_steps must be -1 or an integer >= 1; got 0")
        check_number(self.gamma, "gamma", low=0.0, high=1.0)
        check_number(self.tau, "tau", low=0.0, high=1.0)
        for name in ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps"):
            check_probability(getattr(self, name), name)
        if self.max_grad_norm is not None:
            check_number(self.max_grad_norm, "max_grad_norm", low=0.0)
        _check_flags(self, "double", "check_finite", "prioritized_replay")
        check_probability(self.prioritized_replay_alpha, "prioritized_replay_alpha")
        check_probability(self.prioritized_replay_beta0, "prioritized_replay_beta0")
        check_number(self.prioritized_replay_eps, "prioritized_replay_eps", low=0.0, low_open=True)
        object.__setattr__(self, "net_arch", check_sizes(self.net_arch, "net_arch"))


#: rl-zoo's tuned CartPole-v1 settings (rl-baselines3-zoo, hyperparams/dqn.yml), which
#: carry over unchanged; with ``loss="huber"`` they are SB3's DQN exactly. The zoo trains
#: for 50,000 steps, DQNConfig's default ``horizon``.
ZOO_CARTPOLE: dict[str, Any] = {
    "learning_rate": 2.3e-3,
    "batch_size": 64,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "gamma": 0.99,
    "target_update_interval": 10,
    "train_freq": 256,
    "gradient_steps": 128,
    "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04,
    "net_arch": (256, 256),
    "learning_rate_final": None,
}


@dataclass(frozen=True)
class FittedQConfig:
    """FittedQ's hyperparameters, with those of its default regressor (an MLP)."""

    points_per_iteration: int = 1000
    """m, the experiences gathered with Q_old per round."""
    gamma: float = 0.99
    """The discount."""
    epsilon: float | Schedule = 0.1
    """Epsilon-greedy's rate while gathering: a number or a schedule of the step."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the default MLP regressor."""
    learning_rate: float = 3e-3
    """Adam's step size in each fit of the default MLP regressor."""
    batch_size: int = 128
    """Minibatch size of the default MLP regressor."""
    epochs: int = 10
    """Passes over the data set per fit of the default MLP regressor."""
    min_steps: int = 500
    """The least number of gradient steps per fit of the default MLP regressor."""

    def __post_init__(self) -> None:
        check_integer(self.points_per_iteration, "points_per_iteration", minimum=1)
        check_number(self.gamma, "gamma", low=0.0, high=1.0)
        as_schedule(self.epsilon, "epsilon", 0.0, 1.0)
        object.__setattr__(self, "net_arch", check_sizes(self.net_arch, "net_arch"))
        check_number(self.learning_rate, "learning_rate", low=0.0, low_open=True)
        for name in ("batch_size", "epochs"):
            check_integer(getattr(self, name), name, minimum=1)
        check_integer(self.min_steps, "min_steps", minimum=0)


def step_schedule(config: DQNConfig, step: int) -> tuple[bool, int | None]:
    """What is due after environment step ``step`` of a DQN on one env.

    (whether the target network syncs, the gradient steps of the training round or None):
    the target every ``target_update_interval`` steps; a round every ``train_freq`` steps
    once past ``learning_starts``, of ``gradient_steps`` (-1: ``train_freq``).
    ``DQN.update`` and ``BatchedDQN`` both step by it.
    """
    sync = step % config.target_update_interval == 0
    if step > config.learning_starts and step % config.train_freq == 0:
        return sync, config.train_freq if config.gradient_steps == -1 else config.gradient_steps
    return sync, None


def vector_schedule(
    config: DQNConfig, num_envs: int, vector_steps: int, timesteps: int, round_start: int
) -> tuple[bool, int | None, int]:
    """What is due after vector step ``vector_steps`` of n sub-envs, in SB3's meanings.

    ``timesteps`` counts the env steps so far and ``round_start`` the count when the current
    training round began. Returns (whether the target syncs: every ``max(
    target_update_interval // n, 1)`` vector steps; the gradient steps of the training round
    or None: a round every ``train_freq`` vector steps once ``timesteps > learning_starts``,
    of ``gradient_steps``, -1 meaning the env steps since the last round; where the round
    now starts). ``DQN.update_batch`` and ``BatchedDQN`` both step by it.
    """
    sync = vector_steps % max(config.target_update_interval // num_envs, 1) == 0
    if vector_steps % config.train_freq:
        return sync, None, round_start
    if timesteps <= config.learning_starts:
        return sync, None, timesteps
    collected = timesteps - round_start
    return sync, collected if config.gradient_steps == -1 else config.gradient_steps, timesteps


def batch_refusal(
    config: DQNConfig, observation_space: Any = None, action_space: Any = None
) -> str | None:
    """Why K seeds of ``config`` on these spaces cannot run as one BatchedDQN (None: they can).

    Without spaces, only the configuration is judged (the runner plans its jobs before any
    env is made).
    """
    if config.architecture != "shared":
        return f"architecture {config.architecture!r} (only 'shared' is batched)"
    if getattr(config, "prioritized_replay", False):
        return "prioritized replay (only uniform replay is batched)"
    if observation_space is not None and not isinstance(observation_space, gym.spaces.Box):
        return f"observation space {observation_space} (only Box observations are batched)"
    if action_space is not None and (
        not isinstance(action_space, gym.spaces.Discrete) or int(action_space.start) != 0
    ):
        return f"action space {action_space} (only Discrete(n) actions are batched)"
    return None
