"""Saving and loading bandit agents: arrays in safetensors, everything else as JSON.

An agent's file holds its class name, its constructor arguments (``config``), its learned
arrays (counts, reward sums, ...) and its generators' states, so a loaded agent continues
exactly where the saved one stopped. Loading never runs code from the file.
"""

from __future__ import annotations

import os
from typing import Any, TypeVar

import numpy as np

from rlcore.saving import load_file, save_file

__all__ = ["SavableAgent"]

AgentT = TypeVar("AgentT", bound="SavableAgent")


class SavableAgent:
    """Mixin giving an agent ``save(path)`` and ``Class.load(path)``.

    A subclass provides ``_config()`` (JSON-able constructor arguments), ``_state()``
    (``(arrays, metadata)`` of everything learned) and ``_restore(arrays, metadata)``.
    """

    def _config(self) -> dict[str, Any]:
        raise NotImplementedError

    def _state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        raise NotImplementedError

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        raise NotImplementedError

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save the agent's configuration, learned arrays and generator states to ``path``."""
        arrays, state = self._state()
        metadata = {"agent": type(self).__name__, "config": self._config(), "state": state}
        save_file(path, arrays, metadata)

    @classmethod
    def load(cls: type[AgentT], path: str | os.PathLike[str]) -> AgentT:
        """Load an agent that :meth:`save` wrote; it continues exactly where it stopped."""
        arrays, metadata = load_file(path)
        if metadata.get("agent") != cls.__name__:
            raise ValueError(
                f"{os.fspath(path)!r} holds a {metadata.get('agent')!r} agent, not {cls.__name__!r}"
            )
        agent = cls(**metadata["config"])
        agent._restore(arrays, metadata["state"])
        return agent
