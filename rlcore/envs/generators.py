"""Small MDP families for tests and benchmarks: chains and random MDPs."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from rlcore.envs.tabular import TabularEnv
from rlcore.mdp import TabularMDP
from rlcore.seeding import SeedLike, make_rng

__all__ = ["ChainEnv", "RandomMDPEnv", "chain_mdp", "random_mdp"]


def chain_mdp(
    num_states: int = 5, *, gamma: float = 0.9, reward: float = 1.0, slip: float = 0.0
) -> TabularMDP:
    """A chain 0 .. n-1: action 1 moves right (staying put with probability ``slip``), 0 left.

    Entering the last state, which is terminal, pays ``reward``; nothing else pays. With
    ``slip = 0`` the optimal values are powers of gamma: V*(s) = reward * gamma^(n - 2 - s).

    >>> from rlcore.mdp import value_iteration
    >>> [round(float(v), 6) for v in value_iteration(chain_mdp(4, gamma=0.5)).values]
    [0.25, 0.5, 1.0, 0.0]
    """
    if (
        isinstance(num_states, bool)
        or not isinstance(num_states, (int, np.integer))
        or num_states < 2
    ):
        raise ValueError(f"num_states must be an integer >= 2; got {num_states!r}")
    if not 0.0 <= slip < 1.0:
        raise ValueError(f"slip must be in [0, 1); got {slip!r}")
    last = num_states - 1
    transitions = np.zeros((num_states, 2, num_states))
    for state in range(num_states):
        transitions[state, 0, max(state - 1, 0)] = 1.0
        transitions[state, 1, min(state + 1, last)] += 1.0 - slip
        transitions[state, 1, state] += slip
    rewards = np.zeros((num_states, 2))
    rewards[last - 1, 1] = reward * (1.0 - slip)
    terminal = np.zeros(num_states, dtype=bool)
    terminal[last] = True
    return TabularMDP(transitions, rewards, gamma, terminal=terminal, initial=0)


def random_mdp(
    num_states: int,
    num_actions: int,
    *,
    gamma: float = 0.95,
    branching: int | None = None,
    seed: SeedLike = 0,
) -> TabularMDP:
    """A random MDP: rewards uniform in [0, 1), every state a possible start.

    With ``branching=None`` each row T(s, a, .) is dense, uniform random numbers normalised
    (as pymdptoolbox's ``example.rand``); with ``branching=k`` each row has k random
    successors (sparse storage; drawn with replacement when S > 2048, so duplicates merge).
    """
    rng = make_rng(seed)
    for name, value in (("num_states", num_states), ("num_actions", num_actions)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a positive integer; got {value!r}")
    rewards = rng.random((num_states, num_actions))
    initial = np.full(num_states, 1.0 / num_states)
    if branching is None:
        transitions = rng.random((num_states, num_actions, num_states))
        transitions /= transitions.sum(axis=2, keepdims=True)
        return TabularMDP(transitions, rewards, gamma, initial=initial)
    if not 1 <= branching <= num_states:
        raise ValueError(f"branching must be in 1..{num_states}; got {branching!r}")
    rows = num_states * num_actions
    if num_states <= 2048:  # k distinct successors
        columns = np.argsort(rng.random((rows, num_states)), axis=1)[:, :branching]
    else:  # k successors drawn with replacement (duplicates merge)
        columns = rng.integers(0, num_states, size=(rows, branching))
    weights = rng.random((rows, branching))
    weights /= weights.sum(axis=1, keepdims=True)
    matrix = sp.csr_matrix(
        (weights.ravel(), (np.repeat(np.arange(rows), branching), columns.ravel())),
        shape=(rows, num_states),
    )
    return TabularMDP(matrix, rewards, gamma, initial=initial)


class ChainEnv(TabularEnv):
    """A chain of states with the reward at the far end.

    ## Description
    States 0 .. n-1 in a line; only reaching the end pays (see :func:`chain_mdp`).

    ## Action Space
    ``Discrete(2)``: 0 left, 1 right.

    ## Observation Space
    ``Discrete(num_states)``.

    ## Starting State
    State 0.

    ## Rewards
    ``reward`` on entering the last state, 0 otherwise.

    ## Episode End
    Terminated on reaching the last state; truncated by ``max_episode_steps`` (default 100).

    ## Arguments
    ``num_states=5``, ``gamma=0.9``, ``reward=1.0``, ``slip=0.0``, ``max_episode_steps=100``.
    """

    def __init__(
        self,
        num_states: int = 5,
        *,
        gamma: float = 0.9,
        reward: float = 1.0,
        slip: float = 0.0,
        max_episode_steps: int | None = 100,
        render_mode: str | None = None,
    ) -> None:
        mdp = chain_mdp(num_states, gamma=gamma, reward=reward, slip=slip)
        super().__init__(mdp, max_episode_steps=max_episode_steps, render_mode=render_mode)


class RandomMDPEnv(TabularEnv):
    """A random MDP as an environment.

    ## Description
    See :func:`random_mdp`: random transitions, rewards uniform in [0, 1).

    ## Action Space
    ``Discrete(num_actions)``.

    ## Observation Space
    ``Discrete(num_states)``.

    ## Starting State
    Uniform over all states.

    ## Rewards
    R(s, a) uniform in [0, 1), fixed by ``seed``.

    ## Episode End
    No terminal states; truncated by ``max_episode_steps`` (default 100).

    ## Arguments
    ``num_states=100``, ``num_actions=4``, ``gamma=0.95``, ``branching=5``, ``seed=0``
    (the MDP's, not the episode's), ``max_episode_steps=100``.
    """

    def __init__(
        self,
        num_states: int = 100,
        num_actions: int = 4,
        *,
        gamma: float = 0.95,
        branching: int | None = 5,
        seed: int = 0,
        max_episode_steps: int | None = 100,
        render_mode: str | None = None,
    ) -> None:
        mdp = random_mdp(num_states, num_actions, gamma=gamma, branching=branching, seed=seed)
        super().__init__(mdp, max_episode_steps=max_episode_steps, render_mode=render_mode)
