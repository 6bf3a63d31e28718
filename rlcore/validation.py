"""Argument and space checks every learner shares; each error names the value it refuses.

One signature order everywhere: ``check_x(value, name, ...)``, returning the value as the
type it was checked as (``float``, ``int``, ``str``). Messages read
``"<name> must be <what>; got <value>"``.

>>> check_number(0.5, "learning_rate", low=0.0, high=1.0)
0.5
>>> check_integer(3, "batch_size", minimum=1)
3
>>> try:
...     check_number(1.5, "gamma", low=0.0, high=1.0)
... except ValueError as error:
...     print(error)
gamma must be a number in [0, 1]; got 1.5
>>> import gymnasium as gym
>>> try:
...     check_discrete(99, gym.spaces.Discrete(4), "state")
... except ValueError as error:
...     print(error)
state 99 is outside the observation space Discrete(4)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = [
    "check_choice",
    "check_discrete",
    "check_discrete_spaces",
    "check_env",
    "check_integer",
    "check_number",
    "check_probability",
    "check_seed",
    "check_sizes",
]

_SPACE_OF = {"action": "action space", "state": "observation space"}


def _interval(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is None and high is None:
        return "a finite number"
    if high is None:
        return f"a number {'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"a number {'<' if high_open else '<='} {high:g}"
    return f"a number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def check_number(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite float within the bounds, or a ValueError naming it.

    ``low_open`` / ``high_open`` exclude the bound itself. Bools are not numbers here.
    """
    wanted = _interval(low, high, low_open, high_open)
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise ValueError(f"{name} must be {wanted}; got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be {wanted}; got {value!r}")
    if low is not None and (number <= low if low_open else number < low):
        raise ValueError(f"{name} must be {wanted}; got {value!r}")
    if high is not None and (number >= high if high_open else number > high):
        raise ValueError(f"{name} must be {wanted}; got {value!r}")
    return number


def check_probability(value: Any, name: str) -> float:
    """``value`` as a float in [0, 1] (an exploration rate, a probability), or a ValueError."""
    return check_number(value, name, low=0.0, high=1.0)


def check_integer(
    value: Any, name: str, minimum: int | None = None, maximum: int | None = None
) -> int:
    """``value`` as an int in [minimum, maximum] (either bound may be None), or a ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer{_bounds(minimum, maximum)}; got {value!r}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be an integer{_bounds(minimum, maximum)}; got {value!r}")
    return int(value)


def _bounds(minimum: int | None, maximum: int | None) -> str:
    if minimum is not None and maximum is not None:
        return f" in [{minimum}, {maximum}]"
    if minimum is not None:
        return f" >= {minimum}"
    if maximum is not None:
        return f" <= {maximum}"
    return ""


def check_seed(value: Any, name: str = "seed") -> int:
    """A seed: a non-negative int, or a ValueError naming it."""
    return check_integer(value, name, minimum=0)


def check_choice(value: Any, name: str, choices: Iterable[str]) -> str:
    """``value`` if it is one of ``choices``, else a ValueError listing them."""
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}; got {value!r}")
    return value


def check_sizes(value: Any, name: str) -> tuple[int, ...]:
    """Layer sizes: a non-empty sequence of positive ints, as a tuple; or a ValueError."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
        raise ValueError(f"{name} must list positive layer sizes; got {value!r}")
    for size in value:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"{name} must list positive layer sizes; got {value!r}")
    return tuple(int(size) for size in value)


def check_env(env: Any, learner: str) -> gym.Env[Any, Any]:
    """``env`` if it is a Gymnasium env, else a ValueError naming ``learner`` and the value."""
    if not isinstance(env, gym.Env):
        raise ValueError(f"{learner} needs a gymnasium.Env; got {env!r}")
    return env


def check_discrete_spaces(env: Any, learner: str) -> tuple[int, int]:
    """(S, A) of an env whose observation and action spaces are Discrete from 0, or raise."""
    check_env(env, learner)
    spaces = {"observation": env.observation_space, "action": env.action_space}
    for what, space in spaces.items():
        if not isinstance(space, gym.spaces.Discrete):
            raise ValueError(
                f"{learner} is a tabular learner: it needs a Discrete {what} space; got {space}. "
                "Discretise the env or use a function-approximation learner (rlcore.deep)."
            )
        if int(space.start) != 0:
            raise ValueError(f"{learner} needs a Discrete {what} space starting at 0; got {space}")
    return int(env.observation_space.n), int(env.action_space.n)


def check_discrete(value: Any, space: Any, name: str = "action") -> int:
    """``value`` as an int inside the Discrete ``space``, or a ValueError naming both.

    Accepted: a Python or NumPy integer (or a 0-d integer array) inside the space; refused:
    floats, bools, arrays with elements, anything out of range. ``name`` says what the value
    is (``"action"``, ``"state"``, ``"next_state"``) in the message.
    """
    item = value
    if isinstance(item, np.ndarray) and item.ndim == 0:
        item = item[()]
    kind = name.removeprefix("next_")
    where = _SPACE_OF.get(kind, "space")
    if isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, np.integer)):
        raise ValueError(f"{name} {value!r} is not an integer {kind} of {space}")
    if not space.start <= int(item) < space.start + space.n:
        raise ValueError(f"{name} {value!r} is outside the {where} {space}")
    return int(item)
