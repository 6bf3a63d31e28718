"""Gymnasium wrappers for tabular envs: random starting states (random initialization).

>>> from rlcore.envs import HallwayEnv
>>> env = RandomStartWrapper(HallwayEnv())
>>> sorted({env.reset(seed=seed)[0] for seed in range(20)})  # any non-terminal state
[0, 1, 2, 3]
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.envs.tabular import TabularEnv
from rlcore.envs.toy_text import mdp_from_gymnasium
from rlcore.mdp import TabularMDP

__all__ = ["RandomStartWrapper"]


class RandomStartWrapper(gym.Wrapper[int, int, int, int]):
    """Start every episode in a state drawn uniformly from the non-terminal states.

    The chapter's random initialization: with one Q-table carried over between episodes,
    starting anywhere lets a learner see every state without exploring its way there.

    ## Arguments
    - ``env``: an rlcore TabularEnv (``reset(options={"state": s})``) or a Gymnasium
      toy-text env (FrozenLake, CliffWalking, Taxi), possibly wrapped.
    - ``mdp``: the env's model, to find the non-terminal states; taken from ``env.mdp``
      or built with :func:`~rlcore.envs.mdp_from_gymnasium` when omitted.
    - ``states``: the states to draw from instead (default: every non-terminal state).

    The draw uses the env's own generator (``env.np_random``), so ``reset(seed=...)``
    fixes it. ``reset(options={"state": s})`` still starts in ``s``.
    """

    def __init__(
        self,
        env: gym.Env[int, int],
        *,
        mdp: TabularMDP | None = None,
        states: Any = None,
    ) -> None:
        super().__init__(env)
        unwrapped: Any = env.unwrapped
        is_tabular = isinstance(unwrapped, TabularEnv)
        if not is_tabular and not hasattr(unwrapped, "initial_state_distrib"):
            raise ValueError(
                "RandomStartWrapper needs an rlcore TabularEnv or a Gymnasium toy-text env "
                f"(FrozenLake, CliffWalking, Taxi); got {type(unwrapped).__name__}"
            )
        if mdp is None:
            mdp = unwrapped.mdp if is_tabular else mdp_from_gymnasium(env)
        candidates = np.flatnonzero(~mdp.terminal) if states is None else np.asarray(states)
        if candidates.ndim != 1 or candidates.size == 0:
            raise ValueError(f"states must be a non-empty list of states; got {states!r}")
        if candidates.min() < 0 or candidates.max() >= mdp.num_states:
            raise ValueError(f"states must lie in 0..{mdp.num_states - 1}; got {states!r}")
        self.start_states = candidates.astype(np.int64)
        self._tabular = is_tabular

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Reset the env, then move it to a uniformly drawn start state."""
        observation, info = self.env.reset(seed=seed, options=options)
        if options and "state" in options:
            return observation, info
        index = int(self.env.np_random.integers(self.start_states.size))
        state = int(self.start_states[index])
        if self._tabular:
            return self.env.reset(options={"state": state})
        self.env.unwrapped.s = state  # type: ignore[attr-defined]
        return state, info
