"""The chapter's hallway (section 13.2.8): s0, b, c, d, with +1 on the left and +1000 at the end."""

from __future__ import annotations

import numpy as np

from rlcore.envs.tabular import TabularEnv
from rlcore.mdp import TabularMDP

__all__ = ["LEFT", "RIGHT", "HallwayEnv", "hallway_mdp"]

LEFT, RIGHT = 0, 1
_CHAPTER_NAMES = ("s0", "b", "c", "d")


def hallway_mdp(
    length: int = 4,
    *,
    left_reward: float = 1.0,
    goal_reward: float = 1000.0,
    step_reward: float = 0.0,
    gamma: float = 0.9,
) -> TabularMDP:
    """The hallway as a TabularMDP: states 0..length-1, then the terminal state ``length``.

    Action 0 (left) from state 0 pays ``left_reward`` and ends the episode; action 1 (right)
    from state ``length - 1`` pays ``goal_reward`` and ends it; every other move goes one
    state left or right and pays ``step_reward``.

    >>> mdp = hallway_mdp()
    >>> mdp.state_names
    ('s0', 'b', 'c', 'd', 'end')
    """
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < 1:
        raise ValueError(f"length must be a positive integer; got {length!r}")
    for name, value in (
        ("left_reward", left_reward),
        ("goal_reward", goal_reward),
        ("step_reward", step_reward),
    ):
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite; got {value!r}")
    end = length
    transitions = np.zeros((length + 1, 2, length + 1))
    rewards = np.full((length + 1, 2), float(step_reward))
    for state in range(length):
        transitions[state, LEFT, state - 1 if state > 0 else end] = 1.0
        transitions[state, RIGHT, state + 1 if state < length - 1 else end] = 1.0
    rewards[0, LEFT] = left_reward
    rewards[length - 1, RIGHT] = goal_reward
    transitions[end, :, end] = 1.0
    rewards[end] = 0.0
    terminal = np.zeros(length + 1, dtype=bool)
    terminal[end] = True
    names = _CHAPTER_NAMES if length == 4 else tuple(f"h{i}" for i in range(length))
    return TabularMDP(
        transitions,
        rewards,
        gamma,
        terminal=terminal,
        initial=0,
        state_names=(*names, "end"),
        action_names=("left", "right"),
    )


class HallwayEnv(TabularEnv):
    """The chapter's hallway.

    ## Description
    A corridor of ``length`` states; with the defaults, states 0..3 are the chapter's
    s0, b, c and d. Going left from s0 pays a little at once; the big reward waits at the
    far end, so a learner must propagate it back ``length`` steps (section 13.2.8).

    ## Action Space
    ``Discrete(2)``: 0 is left, 1 is right.

    ## Observation Space
    ``Discrete(length + 1)``: the position, plus the terminal state ``length``.

    ## Starting State
    State 0 (s0).

    ## Rewards
    ``left_reward`` for left from state 0, ``goal_reward`` for right from state
    ``length - 1``, ``step_reward`` for every other move.

    ## Episode End
    Terminated by either of the two paying moves; truncated only by ``max_episode_steps``.

    ## Arguments
    ``length=4``, ``left_reward=1.0``, ``goal_reward=1000.0``, ``step_reward=0.0``,
    ``gamma=0.9`` (the discount of ``env.mdp``), ``max_episode_steps=None``,
    ``render_mode=None`` (``"ansi"``: :meth:`render` returns the hallway as a strip of cells).

    >>> env = HallwayEnv(render_mode="ansi")
    >>> _ = env.reset(seed=0)
    >>> _ = env.step(1)
    >>> print(env.render())
    +1 | s0 |[b ]| c  | d  | +1000

    >>> from rlcore.mdp import value_iteration
    >>> q_star = value_iteration(HallwayEnv().mdp).q_values
    >>> [round(float(q), 6) for q in q_star[0]]  # Q*(s0, left), Q*(s0, right)
    [1.0, 729.0]
    """

    def __init__(
        self,
        length: int = 4,
        *,
        left_reward: float = 1.0,
        goal_reward: float = 1000.0,
        step_reward: float = 0.0,
        gamma: float = 0.9,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        mdp = hallway_mdp(
            length,
            left_reward=left_reward,
            goal_reward=goal_reward,
            step_reward=step_reward,
            gamma=gamma,
        )
        super().__init__(mdp, max_episode_steps=max_episode_steps, render_mode=render_mode)
        self.length = length

    def render(self) -> str | None:
        """In ``"ansi"`` mode, the strip of cells with the agent's in brackets (else None).

        The two paying exits stand at the ends; once an episode has ended the agent is in
        none of the cells and the strip ends with ``(end)``.
        """
        if self.render_mode != "ansi":
            return None
        names = self.mdp.state_names or tuple(str(state) for state in range(self.length + 1))
        width = max(len(name) for name in names[: self.length])
        cells = [
            f"[{name:<{width}}]" if state == self.state else f" {name:<{width}} "
            for state, name in enumerate(names[: self.length])
        ]
        left = float(self.mdp.rewards[0, LEFT])
        goal = float(self.mdp.rewards[self.length - 1, RIGHT])
        strip = f"{left:+g} |" + "|".join(cells) + f"| {goal:+g}"
        return strip + ("  (end)" if self.state == self.length else "")
