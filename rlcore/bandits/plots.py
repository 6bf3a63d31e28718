"""Regret plots, drawn with matplotlib's Agg canvas (no display, no pyplot global state)."""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rlcore.bandits.bounds import lai_robbins_bound
from rlcore.bandits.runner import BatchedBanditResult
from rlcore.evaluation.intervals import INTERVAL_NAME, band

__all__ = ["INTERVAL", "plot_regret", "regret_band", "save_figure"]

INTERVAL = INTERVAL_NAME
"""The band's name (with "over N seeds"): the interval ``rlcore bandit`` prints beside it."""


def save_figure(figure: Figure, path: str | os.PathLike[str]) -> None:
    """Write ``figure`` to ``path`` (format from the suffix) through the Agg canvas."""
    FigureCanvasAgg(figure)
    figure.savefig(os.fspath(path), dpi=100, bbox_inches="tight")


def regret_band(regret: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, low and high over the seeds (axis 0) of ``regret`` (seeds, rounds), per round.

    Each round's interval is :func:`rlcore.evaluation.intervals.band`'s, the interval
    ``rlcore bandit`` prints for the last round, so the band ends where the printed interval
    says. It lies within the seeds' regrets, so never below 0.

    >>> mean, low, high = regret_band(np.array([[0.0, 1.0], [0.0, 3.0], [0.0, 2.0]]))
    >>> mean.tolist(), bool(1.0 <= low[1] <= 2.0 <= high[1] <= 3.0)
    ([0.0, 2.0], True)
    """
    return band(np.asarray(regret, dtype=float))


def plot_regret(
    results: Mapping[str, BatchedBanditResult],
    means: np.ndarray | list[float],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> None:
    """Plot each agent's mean regret with its 95% bootstrap band over seeds, and the bound.

    The round axis is logarithmic; the Lai-Robbins curve is labelled as the asymptotic lower
    bound it is (at a finite horizon regret can lie below it). ``title`` defaults to the
    agents, the arms' means and the number of seeds.
    """
    figure = Figure(figsize=(6.4, 4.8), layout="constrained")
    axes = figure.add_subplot()
    horizon, seeds = 1, 0
    for label, result in results.items():
        mean, low, high = regret_band(result.regret)
        seeds = len(result.regret)
        (line,) = axes.plot(result.rounds, mean, label=f"{label}: mean of {seeds} seeds")
        axes.fill_between(result.rounds, low, high, color=line.get_color(), alpha=0.25,
                          linewidth=0, label=f"{label}: {INTERVAL} over {seeds} seeds")
        horizon = max(horizon, int(result.rounds[-1]))
    start = max(2, min((int(r.rounds[0]) for r in results.values()), default=2))
    rounds = np.unique(np.geomspace(start, max(horizon, start + 1), 200).astype(int))
    per_log = lai_robbins_bound(means, 3) / np.log(3)
    axes.plot(rounds, per_log * np.log(rounds), "k--",
              label="Lai-Robbins asymptotic lower bound\n(finite-horizon regret can lie below it)")
    axes.set_xscale("log")
    arms = ", ".join(f"{float(mean):g}" for mean in means)
    agents = ", ".join(results)
    axes.set_title(title or f"Regret of {agents} on Bernoulli arms ({arms}), {seeds} seeds",
                   fontsize="medium")
    axes.set_xlabel("round t (log scale)")
    axes.set_ylabel("cumulative expected regret")
    axes.grid(alpha=0.3)
    axes.legend(fontsize="small", loc="upper left")
    save_figure(figure, path)
