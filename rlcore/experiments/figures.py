"""Matplotlib figures of an experiment: curves with confidence bands, regret, value heatmaps.

Every function takes plain arrays and returns a :class:`matplotlib.figure.Figure` (made
without pyplot, so no backend or global state is touched), and the report saves the PNG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from scipy.special import stdtrit

__all__ = [
    "Curve",
    "band",
    "common_grid",
    "confidence_interval",
    "curve_figure",
    "regret_figure",
    "value_figure",
]


@dataclass(frozen=True)
class Curve:
    """One learner's curve over seeds: x (P,), values (seeds, P)."""

    label: str
    x: np.ndarray
    values: np.ndarray


def confidence_interval(samples: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """(mean, half-width) of Student's t interval over ``samples`` (half-width 0 for one)."""
    values = np.asarray(samples, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan
    mean = float(values.mean())
    if values.size < 2:
        return mean, 0.0
    quantile = float(stdtrit(values.size - 1, 0.5 + level / 2))
    return mean, quantile * float(values.std(ddof=1)) / math.sqrt(values.size)


def band(values: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Mean (P,) and t-interval half-width (P,) over the seeds (axis 0) of ``values``."""
    count = values.shape[0]
    mean = np.nanmean(values, axis=0)
    if count < 2:
        return mean, np.zeros_like(mean)
    quantile = float(stdtrit(count - 1, 0.5 + level / 2))
    return mean, quantile * np.nanstd(values, axis=0, ddof=1) / math.sqrt(count)


def common_grid(
    series: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 100, smooth: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Put each seed's (x, y) on one x grid (linear interpolation), after a moving average."""
    ends = [float(x[-1]) for x, _ in series if x.size]
    if not ends:
        return np.zeros(0), np.zeros((len(series), 0))
    grid = np.linspace(min(float(x[0]) for x, _ in series if x.size), min(ends), points)
    rows = []
    for x, y in series:
        if smooth > 1 and y.size >= smooth:
            kernel = np.ones(smooth) / smooth
            y = np.convolve(y, kernel, mode="valid")
            x = x[smooth - 1 :]
        rows.append(np.interp(grid, x, y) if x.size else np.full(grid.shape, np.nan))
    return grid, np.vstack(rows)


def _axes(title: str, xlabel: str, ylabel: str) -> tuple[Figure, Axes]:
    figure = Figure(figsize=(6.4, 4.0), dpi=100, layout="constrained")
    axes = figure.add_subplot()
    axes.set_title(title)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    return figure, axes


def curve_figure(
    curves: Sequence[Curve], *, title: str, xlabel: str, ylabel: str, floor: float | None = None
) -> Figure:
    """Mean curve per learner with its 95% confidence band over seeds (clipped at ``floor``)."""
    figure, axes = _axes(title, xlabel, ylabel)
    for curve in curves:
        mean, half = band(curve.values)
        (line,) = axes.plot(curve.x, mean, label=f"{curve.label} (n={curve.values.shape[0]})")
        low = mean - half if floor is None else np.maximum(mean - half, floor)
        axes.fill_between(curve.x, low, mean + half, color=line.get_color(), alpha=0.2)
    if curves:
        axes.legend(fontsize="small")
    return figure


def regret_figure(
    curves: Sequence[Curve], bound: tuple[np.ndarray, np.ndarray] | None, *, title: str
) -> Figure:
    """Cumulative regret per agent with bands, beside the Lai-Robbins lower bound."""
    figure = curve_figure(curves, title=title, xlabel="round", ylabel="cumulative expected regret")
    if bound is not None:
        axes = figure.axes[0]
        axes.plot(*bound, "k--", label="Lai-Robbins bound")
        axes.legend(fontsize="small")
    return figure


def value_figure(
    panels: Sequence[tuple[str, np.ndarray, np.ndarray | None]],
    shape: tuple[int, int],
    arrows: Sequence[str] | None,
    terminal: np.ndarray,
    *,
    title: str,
) -> Figure:
    """Heatmaps of state values with the greedy policy's arrows, one panel per (label, V, pi)."""
    columns = len(panels)
    figure = Figure(figsize=(3.2 * columns + 0.6, 3.4), dpi=100, layout="constrained")
    figure.suptitle(title)
    finite = [v[np.isfinite(v)] for _, v, _ in panels]
    stacked = np.concatenate(finite) if any(f.size for f in finite) else np.zeros(1)
    low, high = float(stacked.min()), float(stacked.max())
    image = None
    for index, (label, values, policy) in enumerate(panels):
        axes = figure.add_subplot(1, columns, index + 1)
        grid = np.asarray(values, dtype=float).reshape(shape)
        image = axes.imshow(grid, cmap="viridis", vmin=low, vmax=high if high > low else low + 1)
        axes.set_title(label, fontsize="small")
        axes.set_xticks([])
        axes.set_yticks([])
        if policy is None or arrows is None:
            continue
        for state, action in enumerate(np.asarray(policy, dtype=int)):
            row, column = divmod(state, shape[1])
            text = "*" if terminal[state] else arrows[int(action)]
            axes.text(column, row, text, ha="center", va="center", color="white", fontsize=11)
    if image is not None:
        figure.colorbar(image, ax=figure.axes, shrink=0.8, label="value")
    return figure
