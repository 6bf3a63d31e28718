"""The sweeps of value iteration: synchronous or Gauss-Seidel, their stopping test, progress.

Both kinds of sweep stop on the same test, MacQueen's bounds on the synchronous Bellman
residual d = B V - V of an iterate V (Puterman, *Markov Decision Processes*, 6.6.3): with
l = min d, u = max d and g = gamma / (1 - gamma), V* lies in [B V + g l, B V + g u] and the
greedy policy of V is g (u - l)-optimal.

- A synchronous sweep computes B V_k, which is V_(k+1), and the bounds of its difference.
- A Gauss-Seidel sweep (Puterman 6.3.3) updates the states one after another in place, in
  increasing and decreasing order by turns, each state reading the values already updated
  in the sweep and solving for its own self-transition. Each sweep also sums B V_k beside
  (in one pass over T, in the order of a synchronous sweep), so the test is the same
  synchronous test, on the values the sweep started from.

On a large sparse model where value flows along long paths (a grid world's goal reached
in many steps) a Gauss-Seidel sweep carries it along the whole path at once, and far fewer
sweeps are needed. On a well-mixing model (every state soon reachable from every other) the
synchronous span test is the faster one: the error of synchronous iterates is nearly a
constant, which MacQueen's bounds take out, while Gauss-Seidel's is not. ``"auto"`` runs a
few sweeps of each from V_0 and goes on with the one whose recent rate predicts the sooner
stop (:func:`choose_sweeps`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlcore.mdp.bellman import BellmanOperator

__all__ = [
    "PROBE_SWEEPS",
    "PROGRESS_DELAY",
    "StoppingTest",
    "SweepRun",
    "choose_sweeps",
    "gauss_seidel_sweeps",
    "progress_bar",
    "synchronous_sweeps",
]

#: Sweeps of each kind that ``"auto"`` runs from V_0 before it chooses (even: both orders).
PROBE_SWEEPS = 6

#: Seconds a solve runs before its progress bar appears.
PROGRESS_DELAY = 1.0


@dataclass(frozen=True)
class StoppingTest:
    """The stopping test on the bounds (l, u) of d = B V - V, and the shift it returns."""

    gamma: float
    tol: float
    stopping: str

    def statistic(self, low: float, high: float) -> float:
        """The figure compared with ``tol``: g (u - l), 2 g max|d|, or max|d| if gamma = 1."""
        if self.gamma == 1.0:
            return max(high, -low)
        factor = self.gamma / (1.0 - self.gamma)
        if self.stopping == "span":
            return factor * (high - low)
        return 2.0 * factor * max(high, -low)

    def shift(self, low: float, high: float) -> float:
        """What is added to B V on return: the midpoint of MacQueen's bounds for "span"."""
        if self.stopping != "span" or self.gamma == 1.0:
            return 0.0
        return self.gamma / (1.0 - self.gamma) * (low + high) / 2.0


@dataclass(frozen=True)
class SweepRun:
    """Where a run of sweeps stopped.

    ``values`` is the iterate the test passed on (``passed``), else the next one to sweep
    from; ``q_values`` its Q-values where the sweeps computed them (synchronous sweeps),
    ``(low, high)`` the bounds of its residual, ``statistics`` the test's figure after
    each sweep.
    """

    values: np.ndarray
    q_values: np.ndarray | None
    low: float
    high: float
    statistics: tuple[float, ...]
    passed: bool

    @property
    def sweeps(self) -> int:
        """The number of sweeps run."""
        return len(self.statistics)


class _Bar:
    """A tqdm bar of sweeps with the stopping statistic beside ``tol``, shown after a delay."""

    def __init__(self, tol: float | None) -> None:
        self.tol = tol
        self.bar: Any = None
        if tol is not None:
            from tqdm import tqdm

            self.bar = tqdm(
                desc="value iteration", unit="sweep", delay=PROGRESS_DELAY, leave=False
            )

    def update(self, statistic: float) -> None:
        """One sweep done; its stopping statistic."""
        if self.bar is not None:
            self.bar.set_postfix_str(f"bound {statistic:.3g}, tol {self.tol:.3g}", refresh=False)
            self.bar.update(1)


@contextmanager
def progress_bar(progress: bool, tol: float) -> Iterator[_Bar]:
    """A bar for the sweeps when ``progress`` (tqdm on stderr, after PROGRESS_DELAY seconds)."""
    bar = _Bar(tol if progress else None)
    try:
        yield bar
    finally:
        if bar.bar is not None:
            bar.bar.close()


Sweeper = Callable[[BellmanOperator, np.ndarray, StoppingTest, int, _Bar], SweepRun]


def synchronous_sweeps(
    operator: BellmanOperator, values: np.ndarray, test: StoppingTest, limit: int, bar: _Bar
) -> SweepRun:
    """Synchronous sweeps V_(k+1) = B V_k from ``values``, at most ``limit`` of them."""
    updated = np.empty_like(values)
    difference = np.empty_like(values)
    statistics: list[float] = []
    low = high = math.nan
    for _ in range(limit):
        q_values, low, high = operator.sweep(values, updated, difference)
        statistics.append(test.statistic(low, high))
        bar.update(statistics[-1])
        if statistics[-1] < test.tol:
            return SweepRun(values, q_values, low, high, tuple(statistics), True)
        values, updated = updated, values
    return SweepRun(values, None, low, high, tuple(statistics), False)


def gauss_seidel_sweeps(
    operator: BellmanOperator, values: np.ndarray, test: StoppingTest, limit: int, bar: _Bar
) -> SweepRun:
    """Gauss-Seidel sweeps from ``values``, increasing state order first, then by turns."""
    updated = np.empty_like(values)
    statistics: list[float] = []
    low = high = math.nan
    for sweep in range(limit):
        low, high = operator.gauss_seidel(values, updated, reverse=sweep % 2 == 1)
        statistics.append(test.statistic(low, high))
        bar.update(statistics[-1])
        if statistics[-1] < test.tol:
            return SweepRun(values, None, low, high, tuple(statistics), True)
        values, updated = updated, values
    return SweepRun(values, None, low, high, tuple(statistics), False)


def _sweeps_to_go(run: SweepRun, tol: float) -> float:
    """Sweeps still needed at the rate of the last two sweeps (inf when not shrinking)."""
    now, before = run.statistics[-1], run.statistics[-3]
    if not 0.0 < now < before:
        return math.inf
    return math.log(tol / now) / math.log(now / before) * 2.0


def choose_sweeps(
    operator: BellmanOperator, values: np.ndarray, test: StoppingTest, limit: int, bar: _Bar
) -> tuple[Sweeper, SweepRun, int]:
    """``"auto"``: PROBE_SWEEPS sweeps of each kind from ``values``, then the sooner to stop.

    Returns the sweeper to go on with, the run to go on from (or a run that passed) and the
    number of sweeps spent. Both kinds start from the same V_0; each is judged by its
    figure after its last sweep and the rate of its last two (one sweep in each order).
    """
    count = min(PROBE_SWEEPS, limit)
    synchronous = synchronous_sweeps(operator, values.copy(), test, count, bar)
    if synchronous.passed or count < 3:
        return synchronous_sweeps, synchronous, synchronous.sweeps
    gauss_seidel = gauss_seidel_sweeps(operator, values, test, min(count, limit - count), bar)
    spent = synchronous.sweeps + gauss_seidel.sweeps
    if gauss_seidel.passed:
        return gauss_seidel_sweeps, gauss_seidel, spent
    if gauss_seidel.sweeps == count and _sweeps_to_go(gauss_seidel, test.tol) < _sweeps_to_go(
        synchronous, test.tol
    ):
        return gauss_seidel_sweeps, gauss_seidel, spent
    return synchronous_sweeps, synchronous, spent
