"""Exact models of Gymnasium's toy-text environments, from their ``unwrapped.P`` tables."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.mdp import TabularMDP

__all__ = ["action_arrows", "grid_shape", "mdp_from_gymnasium"]


def _table(env: gym.Env[Any, Any]) -> Any:
    unwrapped = env.unwrapped
    table = getattr(unwrapped, "P", None)
    observation_space = unwrapped.observation_space
    action_space = unwrapped.action_space
    if (
        not isinstance(table, dict)
        or not isinstance(observation_space, gym.spaces.Discrete)
        or (not isinstance(action_space, gym.spaces.Discrete))
    ):
        raise ValueError(
            f"{type(unwrapped).__name__} has no model: mdp_from_gymnasium needs Discrete "
            "observation and action spaces and a transition table unwrapped.P[s][a] = "
            "[(probability, next_state, reward, terminated), ...] (FrozenLake, CliffWalking, Taxi)"
        )
    return table, int(observation_space.n), int(action_space.n)


def mdp_from_gymnasium(env: gym.Env[Any, Any], *, gamma: float = 0.99) -> TabularMDP:
    """Return the exact TabularMDP of a toy-text env (FrozenLake, CliffWalking, Taxi).

    A state is terminal when some transition enters it with ``terminated=True``; rewards
    R(s, a, s') are kept (averaged over duplicate outcomes) and reduced to R(s, a).
    The start distribution is the env's ``initial_state_distrib`` where it has one.

    >>> import gymnasium as gym
    >>> from rlcore.mdp import value_iteration
    >>> mdp = mdp_from_gymnasium(gym.make("FrozenLake-v1"), gamma=0.99)
    >>> round(float(value_iteration(mdp).values[0]), 4)
    0.542
    """
    table, num_states, num_actions = _table(env)
    transitions = np.zeros((num_states, num_actions, num_states))
    weighted_rewards = np.zeros_like(transitions)
    entered_terminated = np.zeros(num_states, dtype=bool)
    entered_continuing = np.zeros(num_states, dtype=bool)
    for state in range(num_states):
        for action in range(num_actions):
            for probability, next_state, reward, terminated in table[state][action]:
                transitions[state, action, next_state] += probability
                weighted_rewards[state, action, next_state] += probability * reward
                if terminated:
                    entered_terminated[next_state] = True
                else:
                    entered_continuing[next_state] = True
    terminal = entered_terminated
    initial = getattr(env.unwrapped, "initial_state_distrib", None)
    if initial is not None:
        initial = np.asarray(initial, dtype=np.float64)
        initial = initial / initial.sum()
    # Only transitions an episode can make matter: from states reachable from the start
    # without passing through a terminal state.
    mixed = terminal & _entered_continuing(transitions, table, terminal, initial)
    if mixed.any():
        raise ValueError(
            f"state {int(np.argmax(mixed))} is entered both with and without terminated=True, "
            "so it cannot be modelled as a terminal state"
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        transition_rewards = np.where(transitions > 0, weighted_rewards / transitions, 0.0)
    return TabularMDP(transitions, transition_rewards, gamma, terminal=terminal, initial=initial)


def _entered_continuing(
    transitions: np.ndarray, table: Any, terminal: np.ndarray, initial: np.ndarray | None
) -> np.ndarray:
    """States entered with terminated=False from a live state reachable from the start."""
    num_states = terminal.shape[0]
    reachable = np.zeros(num_states, dtype=bool)
    frontier = np.flatnonzero(initial > 0) if initial is not None else np.arange(num_states)
    successors = transitions.sum(axis=1) > 0
    while frontier.size:
        reachable[frontier] = True
        live = frontier[~terminal[frontier]]
        frontier = np.flatnonzero(successors[live].any(axis=0) & ~reachable)
    entered = np.zeros(num_states, dtype=bool)
    for state in np.flatnonzero(reachable & ~terminal):
        for outcomes in table[int(state)].values():
            for probability, next_state, _, terminated in outcomes:
                if probability > 0 and not terminated:
                    entered[next_state] = True
    return entered


def grid_shape(env: gym.Env[Any, Any]) -> tuple[int, int] | None:
    """(height, width) of a grid-shaped env (rlcore grid worlds, FrozenLake, CliffWalking)."""
    unwrapped = env.unwrapped
    shape = getattr(unwrapped, "grid_shape", None)
    if shape is None and getattr(unwrapped, "desc", None) is not None:
        shape = np.asarray(unwrapped.desc).shape  # type: ignore[attr-defined]
    if shape is None and isinstance(getattr(unwrapped, "shape", None), tuple):
        shape = unwrapped.shape  # type: ignore[attr-defined]
    if shape is None or len(shape) != 2:
        return None
    return int(shape[0]), int(shape[1])


#: Arrows per action for grid-shaped envs whose actions are moves, by unwrapped class name.
_ARROWS_BY_CLASS = {
    "FrozenLakeEnv": ("<", "v", ">", "^"),
    "CliffWalkingEnv": ("^", ">", "v", "<"),
    "GridWorldEnv": ("<", "v", ">", "^"),
}


def action_arrows(env: gym.Env[Any, Any]) -> tuple[str, ...] | None:
    """One arrow per action for grid envs whose actions are moves (else None)."""
    return _ARROWS_BY_CLASS.get(type(env.unwrapped).__name__)
