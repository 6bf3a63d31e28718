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

from rlcore.validation import check_integer

__all__ = [
    "Budget",
    "CallbackPoints",
    "EpisodeRecord",
    "RecordsEpisodes",
    "StopReason",
    "StoppingRules",
    "check_budget",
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


class CallbackPoints:
    """When a learner calls ``callback`` (see the module docstring): the one rule for all.

    >>> class Every:
    ...     every = 100
    >>> points = CallbackPoints(Every())
    >>> points.at_step(200), points.at_step(250), points.crossed(150, 210)
    (True, False, True)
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

    def at_step(self, step: int) -> bool:
        """Whether the callback is due after the step that brought the count to ``step``."""
        return self.every is not None and step % self.every == 0

    def at_episode(self, episodes: int) -> bool:
        """Whether it is due at the end of the episode that brought the count to ``episodes``."""
        return self.every_episodes is not None and episodes % self.every_episodes == 0

    def crossed(self, old_step: int, new_step: int) -> bool:
        """Whether a step point lies in (old_step, new_step] (for whole-episode learners)."""
        return self.every is not None and new_step // self.every > old_step // self.every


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
