"""The learn contract every learner keeps: its budget, its callback, and the stopping rules.

**The budget.** ``learn(total_steps=None, *, episodes=None, callback=None, progress=False)``
takes a :class:`Budget`, validated here once for every learner: ``total_steps`` more
environment steps and/or ``episodes`` more finished episodes, whichever runs out first (at
least one of the two; each a non-negative int).

- Step learners (tabular, model-based, DQN, fitted Q) stop exactly at the budget.
- Whole-episode learners (finite differences, REINFORCE) learn from whole episodes, so they
  stop at the first episode end at or after the step budget, as Stable-Baselines3 documents
  for its rollouts; the steps run past the budget count toward the next call's, so that
  ``learn(a); learn(b)`` runs exactly what ``learn(a + b)`` runs.

Either way ``learn(a); learn(b)`` gives the same learner as ``learn(a + b)``: no schedule
depends on how a budget is split into calls (a schedule that needs a horizon takes it from
the learner's configuration).

**The callback.** ``callback(learner)`` is called before the first step of a call and then
at the points :class:`CallbackPoints` names: after every step at which the learner's step
count is a multiple of ``callback.every``, and at the end of every episode that brings the
count of finished episodes to a multiple of ``callback.every_episodes`` (either attribute
may be absent; with neither, ``every`` is 1). Whole-episode learners call it at the end of
the episode in which such a point was reached. Returning False stops ``learn`` there.

**The greedy policy's changes.** A callback whose ``greedy_changes`` attribute is True
(absent: False) asks the learner to log every change of its greedy policy (the first arg
max of a row of Q, ties toward the lowest action) in ``learner.greedy_log``, a
:class:`GreedyLog` of (step, state, new action) events: the callback ``take()``s them and
can judge the policy exactly at the step each change happened, not only at its own points.
The learner reads the attribute before its first call and again after every call, and
stops logging (``greedy_log = None``) once it is False; with no callback, or one that does
not ask, ``greedy_log`` is None. Learners that keep a Q-table and log (the tabular
learners, on both of their paths, and the seeds of a batched run that asks for it) say so
in their docs; for any other learner ``greedy_log`` is absent or None, and a callback can
only judge it at its points.

**The environment's seed.** Every learner seeds its env once, at its first reset, with
:func:`rlcore.seeding.env_seed` of its own seed; every later reset continues the env's own
generator, so a run is a function of the learner's seed alone.

**Stopping rules of the tabular loop** (:class:`StoppingRules`) add to the budget: they
combine, and the loop stops at the first one that fires.

- ``total_steps``: this many environment steps (in this call of ``learn``);
- ``episodes``: this many finished episodes (in this call);
- ``tol`` with ``window``: every update of the last ``window`` steps changed its Q-value by
  less than ``tol`` (the table has settled);
- ``stuck_steps``: the current episode went ``stuck_steps`` steps without entering a state
  it had not visited before in this episode: stuck in one state or cycling in a loop. With
  ``on_stuck="stop"`` learning stops and :class:`StopReason` names the states of the loop;
  with ``"reset"`` the episode is cut short (recorded as an episode) and learning goes on.

>>> Budget.of(1000, None)
Budget(total_steps=1000, episodes=None)
>>> Budget.of(None, None)
Traceback (most recent call last):
...
ValueError: learn needs total_steps or episodes (or both); got neither
>>> StoppingRules(total_steps=10).describe()
'total_steps=10'
>>> StoppingRules()
Traceback (most recent call last):
...
ValueError: give at least one of total_steps, episodes or tol, or learning would never stop
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from rlcore.validation import check_integer

__all__ = [
    "Budget",
    "CallbackPoints",
    "EpisodeRecord",
    "GreedyLog",
    "RecordsEpisodes",
    "StopReason",
    "StoppingRules",
    "check_budget",
    "wants_greedy_changes",
]


@dataclass(frozen=True)
class Budget:
    """One call's budget: ``total_steps`` more steps and/or ``episodes`` more episodes."""

    total_steps: int | None = None
    """Environment steps to run in this call (None: no step limit)."""
    episodes: int | None = None
    """Episodes to finish in this call (None: no episode limit)."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "episodes"):
            value = getattr(self, name)
            if value is not None:
                check_integer(value, name, minimum=0)

    @classmethod
    def of(cls, total_steps: Any, episodes: Any, *, required: bool = True) -> Budget:
        """The budget of a ``learn`` call, validated; at least one of the two when ``required``."""
        if required and total_steps is None and episodes is None:
            raise ValueError("learn needs total_steps or episodes (or both); got neither")
        return cls(total_steps, episodes)


@dataclass
class EpisodeRecord:
    """The finished episodes of a learner's loop, kept in its ``progress`` and its checkpoint.

    Each learner family's loop state extends it with where its episode in progress stands.
    """

    returns: list[float] = field(default_factory=list)
    """The undiscounted return of every finished episode: the reward earned while learning."""
    lengths: list[int] = field(default_factory=list)
    """The length of every finished episode."""


class RecordsEpisodes:
    """A learner whose ``progress`` is an :class:`EpisodeRecord`: the protocol's two views."""

    progress: EpisodeRecord

    @property
    def episode_returns(self) -> list[float]:
        """The undiscounted return of every finished episode (``progress.returns``)."""
        return self.progress.returns

    @property
    def episode_lengths(self) -> list[int]:
        """The length of every finished episode (``progress.lengths``)."""
        return self.progress.lengths


def check_budget(total_steps: Any, episodes: Any) -> tuple[int | None, int | None]:
    """``(total_steps, episodes)`` of :meth:`Budget.of` (for loops that take the pair)."""
    budget = Budget.of(total_steps, episodes)
    return budget.total_steps, budget.episodes


class GreedyLog:
    """The greedy policy's changes since they were last taken (see the module docstring).

    Each event is (step, state, action): after the step that brought the learner's count to
    ``step``, the first arg max of row ``state`` of Q became ``action``. ``greedy`` is the
    greedy policy (S,) after every event recorded so far (the learner keeps it up to date,
    in place), ``initial`` the policy when the log began, before its first event.

    >>> log = GreedyLog(np.zeros(3, dtype=np.int64))
    >>> log.record(5, 2, 1)
    >>> log.greedy.tolist(), len(log)
    ([0, 0, 1], 1)
    >>> [part.tolist() for part in log.take()], len(log)
    ([[5], [2], [1]], 0)
    """

    def __init__(self, greedy: np.ndarray) -> None:
        self.greedy: np.ndarray = greedy
        """The greedy policy (S,) after the events recorded so far (int64)."""
        self.initial: np.ndarray = greedy.copy()
        """The greedy policy when the log began."""
        self._steps: list[int] = []
        self._states: list[int] = []
        self._actions: list[int] = []
        self._parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def record(self, step: int, state: int, action: int) -> None:
        """Log one change: at ``step``, row ``state``'s greedy action became ``action``."""
        self._steps.append(step)
        self._states.append(state)
        self._actions.append(action)
        self.greedy[state] = action
        self._count += 1

    def extend(self, steps: np.ndarray, states: np.ndarray, actions: np.ndarray) -> None:
        """Log changes already applied to :attr:`greedy` (copies of the arrays, in order)."""
        if steps.size:
            self._flush()
            self._parts.append((steps.astype(np.int64), states.astype(np.int64),
                                actions.astype(np.int64)))  # fmt: skip
            self._count += int(steps.size)

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(steps, states, actions) of the changes since the last ``take``, as int64 arrays."""
        changes = self.peek()
        self._parts, self._count = [], 0
        return changes

    def peek(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What :meth:`take` would return, leaving the changes in the log."""
        self._flush()
        parts = self._parts
        if not parts:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty.copy(), empty.copy()
        if len(parts) == 1:
            return parts[0]
        steps, states, actions = (np.concatenate(column) for column in zip(*parts, strict=True))
        return steps, states, actions

    @staticmethod
    def policies_after(base: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The greedy policies (K, S) after each of K changes, in order, starting from ``base``.

        >>> GreedyLog.policies_after(np.zeros(3, dtype=np.int64), np.array([2, 0, 2]),
        ...                          np.array([1, 1, 0])).tolist()
        [[0, 0, 1], [1, 0, 1], [1, 0, 0]]
        """
        count = states.size
        changed = np.full((count, base.size), -1, dtype=np.int64)
        changed[np.arange(count), states] = np.arange(count)
        latest = np.maximum.accumulate(changed, axis=0)  # each state's last change so far
        chosen = np.asarray(actions, dtype=np.int64)[np.maximum(latest, 0)]
        return np.where(latest >= 0, chosen, base[None, :]).astype(np.int64)

    def _flush(self) -> None:
        if self._steps:
            self._parts.append(tuple(  # type: ignore[arg-type]
                np.array(column, dtype=np.int64)
                for column in (self._steps, self._states, self._actions)
            ))
            self._steps, self._states, self._actions = [], [], []


class CallbackPoints:
    """When a learner calls ``callback`` (see the module docstring): the one rule for all.

    ``greedy_changes`` is whether the callback asks for the greedy policy's changes (read
    again with :func:`wants_greedy_changes` after every call).

    >>> class Every:
    ...     every = 100
    >>> points = CallbackPoints(Every())
    >>> points.at_step(200), points.at_step(250), points.crossed(150, 210)
    (True, False, True)
    >>> points.greedy_changes
    False
    """

    def __init__(self, callback: Any) -> None:
        every = getattr(callback, "every", None)
        every_episodes = getattr(callback, "every_episodes", None)
        if every is None and every_episodes is None:
            every = 1
        self.every = None if every is None else check_integer(every, "callback.every", 1)
        self.every_episodes = (
            None
            if every_episodes is None
            else check_integer(every_episodes, "callback.every_episodes", 1)
        )
        self.greedy_changes = wants_greedy_changes(callback)

    def at_step(self, step: int) -> bool:
        """Whether the callback is due after the step that brought the count to ``step``."""
        return self.every is not None and step % self.every == 0

    def at_episode(self, episodes: int) -> bool:
        """Whether it is due at the end of the episode that brought the count to ``episodes``."""
        return self.every_episodes is not None and episodes % self.every_episodes == 0

    def crossed(self, old_step: int, new_step: int) -> bool:
        """Whether a step point lies in (old_step, new_step] (for whole-episode learners)."""
        return self.every is not None and new_step // self.every > old_step // self.every


def wants_greedy_changes(callback: Any) -> bool:
    """Whether ``callback`` asks for the greedy policy's changes (its ``greedy_changes``)."""
    return callback is not None and bool(getattr(callback, "greedy_changes", False))


@dataclass(frozen=True)
class StoppingRules:
    """When the learning loop stops (see the module docstring)."""

    total_steps: int | None = None
    """Environment steps to run in this call."""
    episodes: int | None = None
    """Episodes to finish in this call."""
    tol: float | None = None
    """Largest Q-change per update that counts as settled."""
    window: int = 1000
    """Steps in a row below ``tol`` needed to stop."""
    stuck_steps: int | None = None
    """Steps without a new state in the episode that count as stuck."""
    on_stuck: Literal["stop", "reset"] = "stop"
    """What to do when stuck: stop learning, or cut the episode short and go on."""

    def __post_init__(self) -> None:
        Budget(self.total_steps, self.episodes)
        if self.stuck_steps is not None:
            check_integer(self.stuck_steps, "stuck_steps", minimum=1)
        if self.tol is not None and (
            isinstance(self.tol, bool) or not isinstance(self.tol, (int, float)) or not self.tol > 0
        ):
            raise ValueError(f"tol must be a positive number or None; got {self.tol!r}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ValueError(f"window must be a positive integer; got {self.window!r}")
        if self.on_stuck not in ("stop", "reset"):
            raise ValueError(f"on_stuck must be 'stop' or 'reset'; got {self.on_stuck!r}")
        if self.total_steps is None and self.episodes is None and self.tol is None:
            raise ValueError(
                "give at least one of total_steps, episodes or tol, or learning would never stop"
            )

    def describe(self) -> str:
        """The rules in force, as ``name=value`` pairs."""
        parts = [
            f"{name}={value}"
            for name, value in (
                ("total_steps", self.total_steps),
                ("episodes", self.episodes),
                ("tol", self.tol),
                ("stuck_steps", self.stuck_steps),
            )
            if value is not None
        ]
        return ", ".join(parts)


@dataclass(frozen=True)
class StopReason:
    """Why ``learn`` returned: the rule that fired, when, and what it saw."""

    rule: Literal["total_steps", "episodes", "converged", "stuck", "callback"]
    """The rule that fired."""
    step: int
    """The learner's step count when it stopped."""
    episodes: int
    """Episodes finished so far (all calls)."""
    message: str = ""
    """A sentence for people."""
    states: tuple[int, ...] = field(default=())
    """For ``stuck``: the states visited in the stuck episode."""
    stuck_episodes: int = 0
    """Episodes cut short as stuck in this call (``on_stuck="reset"``)."""
