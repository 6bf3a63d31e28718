"""TabularConfig: the hyperparameters of Q-learning, SARSA and expected SARSA, declared once.

The three learners share every hyperparameter, so they share one frozen dataclass, also
exported as ``QLearningConfig``, ``SarsaConfig`` and ``ExpectedSarsaConfig``. The learners'
constructor keywords, their saved configuration and :func:`rlcore.tabular.run_batched`'s
keywords all derive from it (:func:`rlcore.configuration.build_config`).

>>> from rlcore.schedules import VisitCount
>>> config = QLearningConfig(learning_rate=VisitCount(0.8), exploration="softmax")
>>> config.learning_rate_schedule()(step=0, visits=4) == 1 / 4**0.8
True
>>> config.exploration_strategy()
Softmax(Constant(value=1.0))
>>> TabularConfig(gamma=1.5)
Traceback (most recent call last):
...
ValueError: gamma must be a number in [0, 1]; got 1.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from rlcore.exploration import EpsilonGreedy, Exploration, Greedy, Softmax
from rlcore.schedules import Constant, Schedule, as_schedule
from rlcore.validation import check_choice, check_number

__all__ = [
    "EXPLORATIONS",
    "ExpectedSarsaConfig",
    "QLearningConfig",
    "SarsaConfig",
    "TabularConfig",
    "exploration_settings",
]

#: The exploration strategies a configuration can name.
EXPLORATIONS = ("epsilon_greedy", "greedy", "softmax")


def _plain(value: Any) -> Any:
    """A constant schedule as its number (``Constant(0.1)`` is ``0.1``); else as it is."""
    if isinstance(value, Constant):
        return float(value.value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


@dataclass(frozen=True)
class TabularConfig:
    """The hyperparameters of the tabular TD learners (checked on construction).

    A number given where a schedule is allowed is kept as a float (a ``Constant`` schedule
    is turned into its number), so equal settings give equal configurations.
    """

    learning_rate: float | Schedule = 0.1
    """alpha in [0, 1]: a number or a schedule, e.g. ``visit_count:0.8`` (alpha = 1/n(s,a)^0.8)."""
    gamma: float = 0.99
    """The learner's discount in [0, 1] (its own, whatever the env's model says)."""
    epsilon: float | Schedule = 0.1
    """Epsilon-greedy's exploration rate in [0, 1], a number or a schedule of the step count."""
    exploration: Literal["epsilon_greedy", "greedy", "softmax"] = "epsilon_greedy"
    """The exploration strategy: ``epsilon_greedy`` (uses epsilon), ``greedy`` or ``softmax``."""
    temperature: float | Schedule = 1.0
    """Softmax's (Boltzmann) temperature, positive: P(a|s) ~ exp(Q(s, a) / temperature)."""
    q_init: float = 0.0
    """The initial Q-value of every pair (0 as in the chapter; large values are optimistic)."""
    fast: bool = True
    """Run ``learn`` in the compiled kernel where it can (bit for bit the ``env.step`` loop)."""

    def __post_init__(self) -> None:
        for name, high in (("learning_rate", 1.0), ("epsilon", 1.0), ("temperature", math.inf)):
            value = getattr(self, name)
            as_schedule(value, name, 0.0, high)
            object.__setattr__(self, name, _plain(value))
        if isinstance(self.temperature, float):
            check_number(self.temperature, "temperature", low=0.0, low_open=True)
        object.__setattr__(self, "gamma", check_number(self.gamma, "gamma", low=0.0, high=1.0))
        object.__setattr__(self, "q_init", check_number(self.q_init, "q_init"))
        check_choice(self.exploration, "exploration", EXPLORATIONS)
        if not isinstance(self.fast, (bool, np.bool_)):
            raise ValueError(f"fast must be True or False; got {self.fast!r}")
        object.__setattr__(self, "fast", bool(self.fast))

    def learning_rate_schedule(self) -> Schedule:
        """``learning_rate`` as a schedule (a number as a ``Constant``)."""
        return as_schedule(self.learning_rate, "learning_rate", 0.0, 1.0)

    def exploration_strategy(self) -> Exploration:
        """The strategy ``exploration`` names, built from ``epsilon`` or ``temperature``."""
        if self.exploration == "greedy":
            return Greedy()
        if self.exploration == "softmax":
            return Softmax(self.temperature)
        return EpsilonGreedy(self.epsilon)


#: Q-learning's configuration (the three tabular learners share one).
QLearningConfig = TabularConfig
#: SARSA's configuration (the three tabular learners share one).
SarsaConfig = TabularConfig
#: Expected SARSA's configuration (the three tabular learners share one).
ExpectedSarsaConfig = TabularConfig


def exploration_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """``settings`` with an ``exploration=`` strategy object turned into configuration fields.

    ``exploration=Softmax(0.5)`` becomes ``exploration="softmax", temperature=0.5``,
    ``EpsilonGreedy(e)`` sets ``epsilon``, ``Greedy()`` only the name; the object's values
    replace ``epsilon`` or ``temperature`` given beside it. Names pass through unchanged.

    >>> exploration_settings({"exploration": Softmax(0.5), "gamma": 0.9})
    {'gamma': 0.9, 'exploration': 'softmax', 'temperature': 0.5}
    """
    strategy = settings.get("exploration")
    if isinstance(strategy, EpsilonGreedy):
        converted = {"exploration": "epsilon_greedy", "epsilon": _plain(strategy.epsilon)}
    elif isinstance(strategy, Greedy):
        converted = {"exploration": "greedy"}
    elif isinstance(strategy, Softmax):
        converted = {"exploration": "softmax", "temperature": _plain(strategy.temperature)}
    else:
        return settings
    rest = {key: value for key, value in settings.items() if key != "exploration"}
    return {**rest, **converted}
