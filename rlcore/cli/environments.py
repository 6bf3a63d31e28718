"""Building environments and their models from command-line ids."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import click
import gymnasium as gym
import numpy as np

from rlcore.envs import (
    TabularEnv,
    action_arrows,
    grid_shape,
    make_registered,
    make_registered_vector,
    mdp_from_gymnasium,
)
from rlcore.mdp import TabularMDP

__all__ = [
    "check_output_file",
    "env_model",
    "format_policy",
    "make_env",
    "parse_env_kwargs",
]


def parse_env_kwargs(pairs: tuple[str, ...]) -> dict[str, Any]:
    """Parse ``key=value`` pairs; values are read as JSON-like numbers/bools, else strings."""
    kwargs: dict[str, Any] = {}
    for pair in pairs:
        key, separator, text = pair.partition("=")
        if not separator or not key:
            raise click.ClickException(f"--env-kwarg: expected KEY=VALUE; got {pair!r}")
        lowered = text.lower()
        value: Any
        if lowered in ("true", "false"):
            value = lowered == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
        kwargs[key] = value
    return kwargs


def make_env(
    env_id: str, kwargs: dict[str, Any] | None = None, num_envs: int | None = None
) -> Any:
    """The registered env ``env_id`` with checked ``kwargs``; one-line errors naming the value.

    ``num_envs``: a vector env of that many such sub-envs
    (:func:`rlcore.envs.make_registered_vector`).
    """
    try:
        if num_envs is not None:
            return make_registered_vector(env_id, num_envs, kwargs)
        return make_registered(env_id, kwargs)
    except ValueError as error:
        raise click.ClickException(str(error)) from None


def check_output_file(path: str | Path | None, option: str) -> Path | None:
    """Refuse, before any work, an output file whose folder is missing or not writable."""
    if path is None:
        return None
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise click.ClickException(f"{option} {str(target)!r} is a folder, not a file")
    if not folder.is_dir():
        raise click.ClickException(
            f"{option} {str(target)!r}: folder {str(folder)!r} does not exist"
        )
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise click.ClickException(f"{option} {str(target)!r}: no permission to write there")
    return target


def env_model(env: gym.Env[Any, Any], gamma: float | None) -> TabularMDP:
    """The exact model of a tabular env: ``env.mdp`` for rlcore envs, else from ``unwrapped.P``.

    ``gamma=None`` keeps an rlcore env's own discount, and uses 0.99 for Gymnasium's envs.
    """
    unwrapped = env.unwrapped
    if isinstance(unwrapped, TabularEnv):
        return unwrapped.mdp if gamma is None else unwrapped.mdp.with_gamma(gamma)
    try:
        return mdp_from_gymnasium(env, gamma=0.99 if gamma is None else gamma)
    except ValueError as error:
        raise click.UsageError(str(error)) from None


def _cell_labels(env: gym.Env[Any, Any], mdp: TabularMDP) -> list[str] | None:
    unwrapped = env.unwrapped
    desc = getattr(unwrapped, "desc", None)
    if desc is not None:
        return [cell.decode() if isinstance(cell, bytes) else str(cell) for cell in np.ravel(desc)]
    layout = getattr(unwrapped, "layout", None)
    if layout is not None:
        return [cell for row in layout for cell in row]
    return None


def format_policy(env: gym.Env[Any, Any], mdp: TabularMDP, policy: np.ndarray) -> str:
    """The policy as arrows on the grid for grid-shaped envs, else one line per state.

    Terminal cells show their map letter (or ``*``); other cells show the action's arrow.
    """
    shape, arrows = grid_shape(env), action_arrows(env)
    if shape is not None and arrows is not None and shape[0] * shape[1] == mdp.num_states:
        labels = _cell_labels(env, mdp)
        cells = []
        for state in range(mdp.num_states):
            if mdp.terminal[state]:
                cells.append(labels[state] if labels else "*")
            else:
                cells.append(arrows[int(policy[state])])
        width = shape[1]
        return "\n".join(" ".join(cells[row : row + width]) for row in range(0, len(cells), width))
    names = mdp.action_names
    states = mdp.state_names
    lines = []
    for state in range(mdp.num_states):
        if mdp.terminal[state]:
            continue
        label = states[state] if states else str(state)
        action = int(policy[state])
        lines.append(f"{label}: {names[action] if names else action}")
    return "\n".join(lines)
