"""The model-based learners' hyperparameters: one frozen dataclass per learner.

``ModelBasedAgent(env, gamma=0.9)`` is ``ModelBasedAgent(env, config=ModelBasedConfig(gamma=0.9))``
(:func:`rlcore.configuration.build_config`); these classes are the one place the settings,
their defaults and their ranges are declared. The command line, the experiment files and
the saved files are derived from them (:mod:`rlcore.configuration`).

>>> ModelBasedConfig(exploration="rmax", known_threshold=1).replan
'doubling'
>>> DynaQConfig(planning_steps=-1)
Traceback (most recent call last):
...
ValueError: planning_steps must be an integer >= 0; got -1

This module imports only the bottom floor, so that registries can describe the learners
without building one.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Literal

from rlcore.schedules import Constant, Schedule, as_schedule
from rlcore.validation import check_choice, check_integer, check_number

__all__ = [
    "EXPLORATIONS",
    "REPLANNING",
    "DynaQConfig",
    "Exploration",
    "ModelBasedConfig",
    "PrioritizedSweepingConfig",
    "Replanning",
]

Exploration = Literal["epsilon_greedy", "rmax"]
Replanning = Literal["doubling", "interval"]
#: The exploration strategies of :class:`~rlcore.model_based.ModelBasedAgent`.
EXPLORATIONS: tuple[str, ...] = typing.get_args(Exploration)
#: When it re-plans: when a pair's count doubles, or every ``planning_interval`` steps.
REPLANNING: tuple[str, ...] = typing.get_args(Replanning)


def _keep(config: object, name: str, value: object) -> None:
    """Store a field's checked value (a plain ``float``/``int``, so it saves as JSON)."""
    object.__setattr__(config, name, value)


def _rate(config: object, name: str) -> None:
    """Check a number-or-schedule field in [0, 1]; keep a number (or a Constant) as a float.

    So equal settings give equal configurations: ``epsilon=Constant(0.1)`` is ``epsilon=0.1``.
    """
    schedule = as_schedule(getattr(config, name), name, 0.0, 1.0)
    _keep(config, name, float(schedule.value) if isinstance(schedule, Constant) else schedule)


@dataclass(frozen=True)
class ModelBasedConfig:
    """:class:`~rlcore.model_based.ModelBasedAgent`'s hyperparameters (certainty equivalence)."""

    gamma: float = 0.99
    """Discount of the estimated MDP, in [0, 1) (below 1, so that each re-plan converges)."""
    exploration: Exploration = "epsilon_greedy"
    """``epsilon_greedy`` (a random action with probability epsilon) or ``rmax`` (optimism)."""
    epsilon: float | Schedule = 0.1
    """Epsilon-greedy's exploration rate in [0, 1], a number or a schedule (unused by R-max)."""
    smoothing: float | None = None
    """Laplace pseudo-count c >= 0; None: 1/S for dense models, 0 for R-max and sparse ones."""
    known_threshold: int = 5
    """R-max's m: a pair is known after this many visits (Brafman and Tennenholtz's m)."""
    max_reward: float | None = None
    """R-max's R_max, an upper bound on every reward; None: the largest reward of env.mdp."""
    default_reward: float = 0.0
    """R-hat of unvisited pairs under epsilon-greedy."""
    replan: Replanning = "doubling"
    """``doubling``: re-plan when the pair's count reaches a power of 2 (UCRL2); or ``interval``."""
    planning_interval: int = 1
    """k of ``replan="interval"``: re-plan every k steps (1: every step)."""
    planning_tol: float = 1e-6
    """Value-iteration tolerance of each re-plan (> 0)."""

    def __post_init__(self) -> None:
        _keep(self, "gamma", check_number(self.gamma, "gamma", low=0.0, high=1.0, high_open=True))
        check_choice(self.exploration, "exploration", EXPLORATIONS)
        _rate(self, "epsilon")
        if self.smoothing is not None:
            _keep(self, "smoothing", check_number(self.smoothing, "smoothing", low=0.0))
        _keep(self, "known_threshold", check_integer(self.known_threshold, "known_threshold", 1))
        if self.max_reward is not None:
            _keep(self, "max_reward", check_number(self.max_reward, "max_reward"))
        _keep(self, "default_reward", check_number(self.default_reward, "default_reward"))
        check_choice(self.replan, "replan", REPLANNING)
        interval = check_integer(self.planning_interval, "planning_interval", 1)
        _keep(self, "planning_interval", interval)
        tol = check_number(self.planning_tol, "planning_tol", low=0.0, low_open=True)
        _keep(self, "planning_tol", tol)


@dataclass(frozen=True)
class DynaQConfig:
    """:class:`~rlcore.model_based.DynaQ`'s hyperparameters (Q-learning plus model replay)."""

    learning_rate: float | Schedule = 0.1
    """alpha in [0, 1], a number or a schedule; planning updates use the pair's visit count."""
    gamma: float = 0.99
    """The discount, in [0, 1]."""
    epsilon: float | Schedule = 0.1
    """Epsilon-greedy's exploration rate in [0, 1], a number or a schedule."""
    q_init: float = 0.0
    """The initial Q-value of every pair (large values are optimistic)."""
    planning_steps: int = 10
    """n, the simulated updates per real step; 0 is Q-learning (Sutton and Barto's n)."""

    def __post_init__(self) -> None:
        _rate(self, "learning_rate")
        _keep(self, "gamma", check_number(self.gamma, "gamma", low=0.0, high=1.0))
        _rate(self, "epsilon")
        _keep(self, "q_init", check_number(self.q_init, "q_init"))
        _keep(self, "planning_steps", check_integer(self.planning_steps, "planning_steps", 0))


@dataclass(frozen=True)
class PrioritizedSweepingConfig:
    """:class:`~rlcore.model_based.PrioritizedSweeping`'s hyperparameters."""

    gamma: float = 0.99
    """The discount, in [0, 1]."""
    epsilon: float | Schedule = 0.1
    """Epsilon-greedy's exploration rate in [0, 1], a number or a schedule."""
    q_init: float = 0.0
    """The initial Q-value of every pair (large values are optimistic)."""
    planning_steps: int = 10
    """n, the most backups popped from the queue per real step (Sutton and Barto's n)."""
    priority_threshold: float = 1e-6
    """theta > 0, the smallest |delta| queued (Sutton and Barto's theta)."""

    def __post_init__(self) -> None:
        _keep(self, "gamma", check_number(self.gamma, "gamma", low=0.0, high=1.0))
        _rate(self, "epsilon")
        _keep(self, "q_init", check_number(self.q_init, "q_init"))
        _keep(self, "planning_steps", check_integer(self.planning_steps, "planning_steps", 0))
        threshold = check_number(
            self.priority_threshold, "priority_threshold", low=0.0, low_open=True
        )
        _keep(self, "priority_threshold", threshold)
