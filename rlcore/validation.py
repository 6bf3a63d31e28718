"""Argument and space checks every learner shares; each error names the value it refuses.

>>> import gymnasium as gym
>>> check_discrete(3, gym.spaces.Discrete(4), "state")
3
>>> try:
...     check_discrete(99, gym.spaces.Discrete(4), "state")
... except ValueError as error:
...     print(error)
state 99 is outside the observation space Discrete(4)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["check_discrete", "check_env"]

_SPACE_OF = {"action": "action space", "state": "observation space"}


def check_env(env: Any, learner: str) -> gym.Env[Any, Any]:
    """``env`` if it is a Gymnasium env, else a ValueError naming ``learner`` and the value."""
    if not isinstance(env, gym.Env):
        raise ValueError(f"{learner} needs a gymnasium.Env; got {env!r}")
    return env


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
