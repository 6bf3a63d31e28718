"""Regret plots, drawn with matplotlib's Agg canvas (no display, no pyplot global state)."""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rlcore.bandits.bounds import lai_robbins_bound
from rlcore.bandits.runner import BatchedBanditResult

__all__ = ["plot_regret", "save_figure"]


def save_figure(figure: Figure, path: str | os.PathLike[str]) -> None:
    """Write ``figure`` to ``path`` (format from the suffix) through the Agg canvas."""
    FigureCanvasAgg(figure)
    figure.savefig(os.fspath(path), dpi=100, bbox_inches="tight")


def plot_regret(
    results: Mapping[str, BatchedBanditResult],
    means: np.ndarray | list[float],
    path: str | os.PathLike[str],
) -> None:
    """Plot each agent's mean regret (with its 5-95% band over seeds) and the Lai-Robbins curve."""
    figure = Figure(figsize=(6.4, 4.2))
    axes = figure.add_subplot()
    horizon = 1
    for label, result in results.items():
        low, high = np.percentile(result.regret, [5, 95], axis=0)
        label_text = f"{label} (mean of {len(result.regret)})"
        axes.plot(result.rounds, result.mean_regret, label=label_text)
        axes.fill_between(result.rounds, low, high, alpha=0.2)
        horizon = max(horizon, int(result.rounds[-1]))
    rounds = np.unique(np.geomspace(2, horizon, 200).astype(int))
    per_log = lai_robbins_bound(means, 3) / np.log(3)
    axes.plot(rounds, per_log * np.log(rounds), "k--", label="Lai-Robbins bound")
    axes.set_xlabel("round t")
    axes.set_ylabel("cumulative expected regret")
    axes.legend()
    save_figure(figure, path)
