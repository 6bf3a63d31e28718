"""Matplotlib figures of an experiment, with the one interval rlcore reports.

Every band is :func:`rlcore.evaluation.intervals.band` (re-exported here with
:func:`mean_interval` and :func:`interval_name`): the 95% percentile bootstrap interval of
the mean over seeds that the command line prints too, so the terminal and the report give
the same numbers. It stays inside every range the metric can take (a FrozenLake return in
[0, 1], a gap or a regret >= 0); ``bounds`` clip it to a known range as well.

Every figure function takes plain arrays and returns a :class:`matplotlib.figure.Figure`
(made without pyplot, so no backend or global state is touched); the report saves the PNG.

>>> mean, low, high = mean_interval([0.0, 1.0, 1.0, 1.0])
>>> mean, 0.0 <= low <= mean <= high <= 1.0
(0.75, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import NullFormatter

from rlcore.evaluation.intervals import (
    INTERVAL_NAME,
    Bounds,
    band,
    interval_name,
    mean_interval,
)

__all__ = [
    "INTERVAL_NAME",
    "Curve",
    "ValuePanel",
    "band",
    "coinciding",
    "common_grid",
    "curve_figure",
    "interval_name",
    "mean_interval",
    "policy_cells",
    "regret_figure",
    "value_figure",
]

BOUND_LABEL = "Lai-Robbins asymptotic lower bound"
"""The legend's name for the Lai-Robbins curve."""



@dataclass(frozen=True)
class Curve:
    """One learner's curve over seeds: x (P,), values (seeds, P)."""

    label: str
    x: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class ValuePanel:
    """One panel of a value figure: a title, the state values (S,) and a policy (S,)."""

    label: str
    values: np.ndarray
    policy: np.ndarray | None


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


def coinciding(curves: Sequence[Curve]) -> list[list[str]]:
    """Groups (two or more) of curve labels whose mean curves are equal at every point.

    Equal means within 1e-9 of the figure's range: drawn, such curves hide one another.
    """
    means = [np.nanmean(curve.values, axis=0) for curve in curves]
    finite = np.concatenate([m[np.isfinite(m)] for m in means] or [np.zeros(1)])
    scale = float(np.ptp(finite)) if finite.size else 0.0
    tolerance = 1e-9 * max(scale, 1.0)
    groups: list[list[str]] = []
    placed: set[int] = set()
    for i, first in enumerate(curves):
        if i in placed:
            continue
        group = [first.label]
        for j in range(i + 1, len(curves)):
            same_x = curves[j].x.shape == first.x.shape and np.allclose(curves[j].x, first.x)
            if j not in placed and same_x and np.allclose(means[j], means[i], atol=tolerance,
                                                          rtol=0.0, equal_nan=True):
                group.append(curves[j].label)
                placed.add(j)
        if len(group) > 1:
            groups.append(group)
    return groups


def _axes(title: str, xlabel: str, ylabel: str) -> tuple[Figure, Axes]:
    figure = Figure(figsize=(6.4, 4.0), dpi=100, layout="constrained")
    axes = figure.add_subplot()
    axes.set_title(title)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.grid(alpha=0.3)
    return figure, axes


_DASHES = ("-", "--", ":", "-.")


def curve_figure(
    curves: Sequence[Curve],
    *,
    title: str,
    xlabel: str,
    ylabel: str,
    bounds: Bounds | None = None,
    references: Sequence[tuple[float, str]] = (),
) -> Figure:
    """Mean curve per learner with its 95% bootstrap band over seeds (:func:`band`).

    ``bounds`` clip the bands to the metric's known range; ``references`` are horizontal
    lines (value, label), e.g. V*(s0). Curves that coincide get distinct dash patterns so
    that each stays visible.
    """
    figure, axes = _axes(title, xlabel, ylabel)
    dashes = {label: index for group in coinciding(curves) for index, label in enumerate(group)}
    for curve in curves:
        mean, low, high = band(curve.values, bounds=bounds)
        style = _DASHES[dashes.get(curve.label, 0) % len(_DASHES)]
        seeds = curve.values.shape[0]
        label = f"{curve.label} ({seeds} seed{'s' if seeds != 1 else ''})"
        (line,) = axes.plot(curve.x, mean, style, label=label, linewidth=1.6)
        axes.fill_between(curve.x, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    for value, label in references:
        axes.axhline(value, color="black", linestyle="--", linewidth=1.0, label=label)
    if curves or references:
        _legend(axes, shaded=_shaded(curves))
    return figure


def _shaded(curves: Sequence[Curve]) -> int | bool:
    """False without bands (one seed), the seed count all curves share, else True."""
    counts = {curve.values.shape[0] for curve in curves}
    if max(counts, default=1) < 2:
        return False
    return counts.pop() if len(counts) == 1 else True


def _legend(axes: Axes, *, shaded: int | bool, below: bool = False) -> None:
    """The axes' labelled lines, and one grey patch naming the bands when there are any."""
    handles: list[object] = list(axes.get_legend_handles_labels()[0])
    if shaded is not False:
        count = None if shaded is True else shaded
        handles.append(Patch(color="grey", alpha=0.3, label=f"shaded: {interval_name(count)}"))
    if below:  # outside the axes, where no curve can hide under it
        axes.legend(handles=handles, fontsize="small", loc="upper center", ncol=2,
                    bbox_to_anchor=(0.5, -0.16))
    else:
        axes.legend(handles=handles, fontsize="small")


def regret_figure(
    curves: Sequence[Curve], bound: tuple[np.ndarray, np.ndarray] | None, *, title: str
) -> Figure:
    """Cumulative regret per agent with bands, beside the Lai-Robbins curve; log axes.

    The round axis is logarithmic, so the early rounds, where logarithmic regret grows
    fastest, take their share of the width; so is the regret axis when every mean is
    positive, so that agents a factor of ten apart stay apart instead of merging near zero.
    The bound is labelled asymptotic: at a finite horizon regret may lie below it.
    """
    figure = curve_figure(
        curves, title=title, xlabel="round t (log scale)", ylabel="cumulative expected regret"
    )
    axes = figure.axes[0]
    axes.set_xscale("log")
    means = [np.nanmean(curve.values, axis=0) for curve in curves]
    if means and all(np.all(mean > 0) for mean in means):
        axes.set_yscale("log")
        axes.set_ylabel("cumulative expected regret (log scale)")
        low, high = axes.get_ylim()
        ticks = [m * 10.0**k for k in range(-3, 9) for m in (1, 2, 5) if low <= m * 10.0**k <= high]
        axes.set_yticks(ticks, [f"{tick:g}" for tick in ticks])
        axes.yaxis.set_minor_formatter(NullFormatter())
    if bound is not None:
        axes.plot(*bound, "k--", linewidth=1.2, label=f"{BOUND_LABEL}\n(finite-horizon regret "
                  "can lie below it)")
    _legend(axes, shaded=_shaded(curves), below=True)
    figure.set_size_inches(6.4, 5.2)
    return figure


def policy_cells(
    policy: np.ndarray | None,
    terminal: np.ndarray,
    arrows: Sequence[str],
    terminal_labels: Sequence[str] | None = None,
) -> list[str]:
    """One text per state: a terminal state's map letter (or ``*``), else its action's arrow.

    As ``rlcore solve`` prints a policy: FrozenLake's holes are ``H`` and its goal ``G``.

    >>> policy_cells(np.array([2, 0, 0]), np.array([False, True, True]), "<v>^", "SHG")
    ['>', 'H', 'G']
    """
    cells = []
    for state, done in enumerate(np.asarray(terminal, dtype=bool)):
        if done:
            cells.append(terminal_labels[state] if terminal_labels is not None else "*")
        elif policy is None:
            cells.append("")
        else:
            action = int(policy[state])
            cells.append(arrows[action] if action < len(arrows) else str(action))
    return cells


def value_figure(
    panels: Sequence[ValuePanel],
    shape: tuple[int, int],
    terminal: np.ndarray,
    arrows: Sequence[str],
    *,
    title: str,
    terminal_labels: Sequence[str] | None = None,
    state_names: Sequence[str] | None = None,
) -> Figure:
    """Heatmaps of state values with each state's policy cell (:func:`policy_cells`).

    ``shape`` is the grid (rows, columns); a one-row shape draws a strip of cells (the
    hallway), with ``state_names`` under it. Panels stack two to a row (one per row for
    strips), sharing one colour scale; each non-terminal cell shows its value too when the
    grid is small enough to read it.
    """
    strip = shape[0] == 1
    columns = 1 if strip else min(2, len(panels))
    rows = math.ceil(len(panels) / columns)
    size = (6.4, 0.9 + 1.25 * rows) if strip else (3.0 * columns + 1.0, 3.0 * rows + 0.5)
    figure = Figure(figsize=size, dpi=100, layout="constrained")
    figure.suptitle(title)
    finite = np.concatenate([p.values[np.isfinite(p.values)] for p in panels] or [np.zeros(1)])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    high = high if high > low else low + 1.0
    image = None
    for index, panel in enumerate(panels):
        axes = figure.add_subplot(rows, columns, index + 1)
        grid = np.asarray(panel.values, dtype=float).reshape(shape)
        image = axes.imshow(grid, cmap="viridis", vmin=low, vmax=high, aspect="equal")
        axes.set_title(panel.label, fontsize="small")
        axes.set_yticks([])
        if strip and state_names is not None:
            axes.set_xticks(range(shape[1]), list(state_names)[: shape[1]], fontsize="small")
        else:
            axes.set_xticks([])
        cells = policy_cells(panel.policy, terminal, arrows, terminal_labels)
        show_values = shape[0] * shape[1] <= 64
        for state, text in enumerate(cells):
            row, column = divmod(state, shape[1])
            value = float(grid[row, column])
            bright = np.isfinite(value) and (value - low) / (high - low) > 0.6
            colour = "black" if bright else "white"
            if show_values and not terminal[state] and np.isfinite(value):
                number = f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"
                axes.text(column, row + 0.3, number, ha="center", va="center",
                          color=colour, fontsize=7)
                axes.text(column, row - 0.1, text, ha="center", va="center", color=colour,
                          fontsize=12, fontweight="bold")
            else:
                axes.text(column, row, text, ha="center", va="center", color=colour,
                          fontsize=12, fontweight="bold")
    if image is not None:
        figure.colorbar(image, ax=figure.axes, shrink=0.8, label="state value")
    return figure
