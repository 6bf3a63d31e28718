"""TabularEnv: a Gymnasium environment that samples a TabularMDP as a black box."""

from __future__ import annotations

import bisect
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp
from gymnasium import spaces

from rlcore.mdp import TabularMDP
from rlcore.validation import check_discrete

__all__ = ["TabularEnv", "check_discrete_action"]


def check_discrete_action(action: Any, space: Any) -> int:
    """Return ``action`` as an int, or raise naming the action space and the bad value."""
    return check_discrete(action, space, "action")


class TabularEnv(gym.Env):
    """A Gymnasium environment over a TabularMDP.

    ## Description
    Samples the MDP's model as a simulator: the learner sees only states, actions and
    rewards, while ``env.mdp`` keeps the model for exact diagnostics.

    ## Action Space
    ``Discrete(A)``.

    ## Observation Space
    ``Discrete(S)``: the state index.

    ## Starting State
    Drawn from ``mdp.initial``.

    ## Rewards
    R(s, a, s') when the MDP was built with one, else R(s, a).

    ## Episode End
    Terminated on entering a terminal state of the MDP; truncated only after
    ``max_episode_steps`` steps (when given).

    ## Arguments
    - ``mdp``: the TabularMDP.
    - ``max_episode_steps``: optional time limit (truncation).

    >>> from rlcore.envs import HallwayEnv
    >>> env = HallwayEnv()
    >>> env.reset(seed=0)
    (0, {})
    >>> env.step(0)
    (4, 1.0, True, False, {})
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"]}  # noqa: RUF012

    def __init__(
        self,
        mdp: TabularMDP,
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(mdp, TabularMDP):
            raise TypeError(f"mdp must be a TabularMDP; got {type(mdp).__name__}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be a positive integer; got {max_episode_steps!r}"
            )
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi'; got {render_mode!r}")
        self.mdp = mdp
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(mdp.num_states)
        self.action_space = spaces.Discrete(mdp.num_actions)
        matrix = sp.csr_matrix(mdp.transition_matrix)
        matrix.eliminate_zeros()
        self._indptr = matrix.indptr
        self._next_states = matrix.indices
        self._cumulative = _row_cumsum(matrix)
        self._initial_cumulative = np.cumsum(mdp.initial)
        self._rewards = mdp.rewards
        self._transition_rewards = mdp.transition_rewards
        self._terminal = mdp.terminal
        self._state = 0
        self._elapsed = 0
        self._done = True

    @property
    def state(self) -> int:
        """The current state."""
        return self._state

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start an episode from ``mdp.initial`` (or ``options["state"]`` when given)."""
        super().reset(seed=seed)
        if options and "state" in options:
            state = check_discrete(options["state"], self.observation_space, "state")
        else:
            u = float(self.np_random.random()) * float(self._initial_cumulative[-1])
            state = min(
                int(np.searchsorted(self._initial_cumulative, u, side="right")),
                self.mdp.num_states - 1,
            )
        self._state, self._elapsed, self._done = state, 0, False
        return state, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Take ``action``: sample s' ~ T(s, a, .), pay the reward, report the episode's end."""
        if self._done:
            raise RuntimeError("the episode has ended (or never started); call reset() first")
        action = check_discrete_action(action, self.action_space)
        state = self._state
        row = state * self.mdp.num_actions + action
        low, high = int(self._indptr[row]), int(self._indptr[row + 1])
        if high - low == 1:
            next_state = int(self._next_states[low])
        else:
            u = float(self.np_random.random()) * float(self._cumulative[high - 1])
            position = min(bisect.bisect_right(self._cumulative, u, low, high), high - 1)
            next_state = int(self._next_states[position])
        if self._transition_rewards is None:
            reward = float(self._rewards[state, action])
        else:
            reward = float(self._transition_rewards[state, action, next_state])
        terminated = bool(self._terminal[next_state])
        self._elapsed += 1
        truncated = (
            not terminated
            and self.max_episode_steps is not None
            and self._elapsed >= self.max_episode_steps
        )
        self._state, self._done = next_state, terminated or truncated
        return next_state, reward, terminated, truncated, {}

    def render(self) -> str | None:
        """Return the current state as text in ``"ansi"`` mode."""
        if self.render_mode != "ansi":
            return None
        names = self.mdp.state_names
        return f"state {self._state}" + (f" ({names[self._state]})" if names else "")


def _row_cumsum(matrix: sp.csr_matrix) -> np.ndarray:
    """Cumulative probabilities within each CSR row (restarting at every row)."""
    data = matrix.data.astype(np.float64)
    running = np.cumsum(data)
    starts = matrix.indptr[:-1]
    offsets = np.zeros(matrix.shape[0])
    nonempty = matrix.indptr[1:] > starts
    offsets[nonempty] = (running - data)[starts[nonempty]]
    return running - np.repeat(offsets, np.diff(matrix.indptr))
