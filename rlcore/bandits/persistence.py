"""Saving and loading bandit agents: arrays in safetensors, everything else as JSON.

An agent's file holds its class name, its constructor arguments (``config``), its learned
arrays (counts, reward sums, ...) and its generators' states, so a loaded agent continues
exactly where the saved one stopped. Loading never runs code from the file.
"""

from __future__ import annotations

import os
from typing import Any, TypeVar

import numpy as np

from rlcore.saving import SavedFile, load_file, save_file

__all__ = ["SavableAgent", "check_restored_arrays"]

AgentT = TypeVar("AgentT", bound="SavableAgent")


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
    """Mixin giving an agent ``save(path)`` and ``Class.load(path)``.

    A subclass provides ``_config()`` (JSON-able constructor arguments), ``_state()``
    (``(arrays, metadata)`` of everything learned) and ``_restore(arrays, metadata)``.
    Loading builds the agent from the configuration only after checking that every saved
    array has as many rows as the configuration has arms (so a file cannot size an
    allocation beyond its own data), then checks each array against the agent's own.
    """

    #: Configuration keys besides ``num_arms`` that size the agent's arrays: (key, axis).
    sizing_axes: tuple[tuple[str, int], ...] = ()

    def _config(self) -> dict[str, Any]:
        raise NotImplementedError

    def _state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        raise NotImplementedError

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        raise NotImplementedError

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save the agent's configuration, learned arrays and generator states to ``path``."""
        arrays, state = self._state()
        save_file(path, arrays, learner=type(self).__name__, config=self._config(), state=state)

    @classmethod
    def _check_sizes(cls, saved: SavedFile) -> None:
        sizes = [("num_arms", 0), *cls.sizing_axes]
        for key, axis in sizes:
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
            agent = cls(**saved.config)
            check_restored_arrays(saved, agent._state()[0], "")
            agent._restore(saved.arrays, saved.state)
        return agent
