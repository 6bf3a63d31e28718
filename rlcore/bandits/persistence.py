"""Building, saving and loading bandit agents: arrays in safetensors, everything else as JSON.

An agent's file holds its class name, its configuration (``config``: the problem's sizes,
``num_arms`` and, for the linear agents, ``dimension``, then its ``seed`` and
``config_to_dict`` of its configuration dataclass), its learned arrays (counts, reward
sums, ...) and its generators' states, so a loaded agent continues exactly where the saved
one stopped. Loading never runs code from the file.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np

from rlcore.configuration import build_config, config_from_dict, config_to_dict
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.schedules import SCHEDULE_TYPES
from rlcore.validation import check_integer, check_seed

__all__ = ["Checkpointable", "SavableAgent", "check_restored_arrays"]

AgentT = TypeVar("AgentT", bound="SavableAgent")


class Checkpointable(Protocol):
    """An agent whose learned state can be taken out and put back (what saving needs)."""

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """``(arrays, metadata)`` of everything learned (metadata is JSON)."""

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""


def check_restored_arrays(saved: SavedFile, expected: dict[str, np.ndarray], prefix: str) -> None:
    """Refuse saved arrays (under ``prefix``) whose names or shapes differ from ``expected``."""
    held = {name: saved.arrays[prefix + name] for name in expected if prefix + name in saved.arrays}
    if set(held) != set(expected):
        missing = sorted(set(expected) - set(held))
        raise saved.error(f"the file lacks the agent's arrays {missing}")
    for name, array in expected.items():
        if np.shape(held[name]) != np.shape(array):
            raise saved.error(
                f"the array {prefix + name!r} has shape {np.shape(held[name])}; the agent's is "
                f"{np.shape(array)}"
            )


class SavableAgent:
    """Base of the savable agents: sizes, seed and configuration; ``save`` and ``load``.

    A subclass names its configuration dataclass (``config_class``) and offers ``state()``
    and ``restore(arrays, metadata)`` (:class:`Checkpointable`). Loading builds the agent
    from the file's sizes, seed and configuration only after checking that every saved
    array has as many rows as the file has arms (and columns as it has ``dimension``, where
    there is one), so a file cannot size an allocation beyond its own data; then it checks
    each array against the agent's own.
    """

    config_class: ClassVar[type[Any]]
    #: Sizes besides ``num_arms`` that are constructor arguments and size arrays: (key, axis).
    sizing_axes: ClassVar[tuple[tuple[str, int], ...]] = ()

    def __init__(self, num_arms: int, *, seed: int, config: Any, settings: dict[str, Any]) -> None:
        self.num_arms = check_integer(num_arms, "num_arms", minimum=1)
        self.seed = check_seed(seed)
        self.config = build_config(self.config_class, config, settings, type(self).__name__)

    @classmethod
    def size_names(cls) -> tuple[str, ...]:
        """The constructor's positional sizes: ``("num_arms",)`` plus the sizing axes'."""
        return ("num_arms", *(key for key, _ in cls.sizing_axes))

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """``(arrays, metadata)`` of everything learned; each agent gives its own."""
        raise NotImplementedError

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave; each agent gives its own."""
        raise NotImplementedError

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save the agent's sizes, seed, configuration, learned arrays and generator states."""
        for item in dataclasses.fields(self.config):
            value = getattr(self.config, item.name)
            if callable(value) and not isinstance(value, SCHEDULE_TYPES):
                raise TypeError(
                    f"an agent with a callable {item.name} schedule cannot be saved; got "
                    f"{value!r} (use an rlcore.schedules schedule)"
                )
        sizes = {name: getattr(self, name) for name in self.size_names()}
        config = {**sizes, "seed": self.seed, **config_to_dict(self.config)}
        arrays, state = self.state()
        save_file(path, arrays, learner=type(self).__name__, config=config, state=state)

    @classmethod
    def _check_sizes(cls, saved: SavedFile) -> None:
        for key, axis in [("num_arms", 0), *cls.sizing_axes]:
            value = saved.config[key]
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise saved.error(f"its {key} is not a positive int: {value!r}")
            for name, array in saved.arrays.items():
                if array.ndim > axis and array.shape[axis] != value:
                    raise saved.error(
                        f"its {key} is {value}, but the array {name!r} has shape {array.shape}"
                    )

    @classmethod
    def load(cls: type[AgentT], path: str | os.PathLike[str]) -> AgentT:
        """Load an agent that :meth:`save` wrote; it continues exactly where it stopped."""
        saved = load_file(path, learner=cls.__name__)
        with saved.reading():
            cls._check_sizes(saved)
            settings = dict(saved.config)
            sizes = [settings.pop(name) for name in cls.size_names()]
            seed = settings.pop("seed")
            config = config_from_dict(cls.config_class, settings, owner=cls.__name__)
            agent = cls(*sizes, seed=seed, config=config)  # type: ignore[call-arg]
            check_restored_arrays(saved, agent.state()[0], "")
            agent.restore(saved.arrays, saved.state)
        return agent
