"""The table ``rlcore experiment`` ends with: each row's final figures, read from the store.

One section per grid, one row per environment x learner label, with only the columns that
apply to the row's kind:

- exact solutions: the discount, V*(s0) and the solver's iterations;
- learners of an MDP: the final greedy return (Monte Carlo, undiscounted), and where the
  model is known the greedy policy's exact V^pi(s0) beside V*(s0) (discounted at the
  learner's gamma), and the first step at which the policy was epsilon-optimal (exact to
  the step for the tabular learners, else the first measured step; ``k/N``: how many
  seeds got there), with the successes before it when the grid counts
  them (``success_return``);
- bandit agents: the final regret beside the Lai-Robbins bound and their ratio.

Every figure is the mean over the finished seeds with its 95% bootstrap interval over them
(:mod:`rlcore.cli.intervals`), each grid's heading names the interval, and the lines stay
within 100 columns (an environment column only when a grid has several; a table that
would be wider, with long labels of swept settings, gives each row's label a line of its own).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from rlcore.cli.intervals import bootstrap_estimate, estimate_text, interval_name
from rlcore.cli.intervals import number_text as number
from rlcore.evaluation.diagnostics import GAP, POLICY_VALUE
from rlcore.experiments.findings import first_epsilon_optimal
from rlcore.experiments.registry import LEARNERS
from rlcore.experiments.runs import EPISODE_RETURN, GREEDY_RETURN
from rlcore.experiments.store import ResultsStore

__all__ = ["WIDTH", "experiment_summary"]

#: The width the summary's own text keeps to (a table grows with long learner labels).
WIDTH = 100

_LEGENDS = {
    "mdp": (
        "return: the greedy policy's undiscounted Monte Carlo return at the last measurement; "
        "V^pi(s0), V*(s0): exact values of the greedy and the optimal policy, discounted "
        "at gamma; steps to e-opt: the first step with V*(s0) - V^pi(s0) <= e (exact for "
        "tabular learners, else the first measured one; k/N: seeds that reached it); "
        "successes: episodes that reached the grid's success_return before that step"
    ),
    "bandit": (
        "Lai-Robbins: the asymptotic lower bound on regret at the horizon; finite-horizon "
        "regret can lie below it"
    ),
    "solver": "V*(s0): the optimal value, discounted at gamma (exact)",
}


@dataclass
class _Cell:
    """The runs of one grid x env x learner label."""

    grid: str
    env: dict[str, Any]
    label: str
    learner: str
    runs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def finished(self) -> list[dict[str, Any]]:
        """The finished runs, the ones with figures."""
        return [run for run in self.runs if run["status"] == "finished"]


def _cells(store: ResultsStore) -> list[_Cell]:
    cells: dict[tuple[str, str, str], _Cell] = {}
    for run in store.runs():
        config = run["config"]
        key = (config["grid"], config["env"]["label"], config["label"])
        cell = cells.setdefault(key, _Cell(key[0], config["env"], key[2], config["learner"]))
        cell.runs.append(run)
    return list(cells.values())


def _last(store: ResultsStore, run: dict[str, Any], name: str) -> float:
    rows = store.metric_rows(run["id"], name)
    return rows[-1][2] if rows else math.nan


def _estimate(values: Sequence[float]) -> str:
    return estimate_text(bootstrap_estimate(values))


def _reached(store: ResultsStore, cell: _Cell, headers: list[str]) -> list[float]:
    """Each run's first epsilon-optimal step (NaN: never); adds its column's header."""
    measure = cell.runs[0]["config"]["measure"]
    headers.append(f"steps to {measure['epsilon']:g}-opt")
    hits = [
        first_epsilon_optimal(
            run, store.metric_rows(run["id"], GAP), partial(store.metric_rows, run["id"],
                                                             EPISODE_RETURN)
        )
        for run in cell.finished
    ]  # fmt: skip
    return [math.nan if hit is None else float(hit[0]) for hit in hits]


def _successes(store: ResultsStore, cell: _Cell, reached: list[float]) -> str:
    threshold = cell.runs[0]["config"]["measure"]["success_return"]
    counts = [
        sum(
            1
            for step, _, value in store.metric_rows(run["id"], EPISODE_RETURN)
            if value >= threshold and (step or 0) <= first
        )
        for run, first in zip(cell.finished, reached, strict=True)
        if math.isfinite(first)
    ]
    return _estimate(counts)


def _mdp_row(store: ResultsStore, cell: _Cell) -> tuple[list[str], list[str]]:
    runs = cell.finished
    gamma = runs[0]["config"]["config"].get("gamma")
    headers = ["learner", "gamma", "return"]
    row = [cell.label, "-" if gamma is None else f"{gamma:g}"]
    row.append(_estimate([_last(store, run, GREEDY_RETURN) for run in runs]))
    values = [_last(store, run, POLICY_VALUE) for run in runs]
    if any(math.isfinite(value) for value in values):
        gaps = [_last(store, run, GAP) for run in runs]
        optimal = bootstrap_estimate([v + g for v, g in zip(values, gaps, strict=True)])
        headers += ["V^pi(s0)", "V*(s0)"]
        row += [_estimate(values), number(optimal.mean)]
        reached = _reached(store, cell, headers)
        hits = [step for step in reached if math.isfinite(step)]
        row.append(f"{_estimate(hits) if hits else 'never'} {len(hits)}/{len(runs)}")
        if runs[0]["config"]["measure"].get("success_return") is not None:
            headers.append("successes")
            row.append(_successes(store, cell, reached) if hits else "-")
    return headers, row


def _bandit_row(store: ResultsStore, cell: _Cell) -> tuple[list[str], list[str]]:
    runs = cell.finished
    results = [run["result"] or {} for run in runs]
    regret = bootstrap_estimate([float(result.get("final_regret", math.nan)) for result in results])
    bounds = [result.get("lai_robbins") for result in results]
    headers, row = ["agent", "final regret"], [cell.label, estimate_text(regret)]
    if bounds and bounds[0] is not None:
        headers += ["Lai-Robbins", "regret / bound"]
        ratio = regret.mean / bounds[0] if bounds[0] > 0 else math.nan
        row += [number(bounds[0]), number(ratio)]
    return headers, row


def _solver_row(store: ResultsStore, cell: _Cell) -> tuple[list[str], list[str]]:
    runs = cell.finished
    gammas = [(run["result"] or {}).get("gamma", math.nan) for run in runs]
    return (
        ["solver", "gamma", "V*(s0)", "iterations"],
        [
            cell.label,
            number(bootstrap_estimate(gammas).mean),
            _estimate([_last(store, run, "solve/optimal_value") for run in runs]),
            _estimate([_last(store, run, "solve/iterations") for run in runs]),
        ],
    )


_ROWS: dict[str, Callable[[ResultsStore, _Cell], tuple[list[str], list[str]]]] = {
    "mdp": _mdp_row,
    "bandit": _bandit_row,
    "solver": _solver_row,
}


def _columns(lines: Sequence[Sequence[str]], indent: str) -> list[str]:
    """Left-aligned columns, two spaces apart."""
    widths = [max(len(line[column]) for line in lines) for column in range(len(lines[0]))]
    return [
        (indent + "  ".join(text.ljust(width) for text, width in zip(line, widths, strict=True)))
        .rstrip()
        for line in lines
    ]


def _table(headers: list[str], rows: list[list[str]], names: int) -> list[str]:
    """The table, indented by two, or stacked if wider than WIDTH.

    Stacked, each row's first ``names`` cells (env, learner label) go on a line of their
    own above its figures.
    """
    lines = _columns([headers, *rows], "  ")
    if max(len(line) for line in lines) <= WIDTH:
        return lines
    figures = _columns([headers[names:], *(row[names:] for row in rows)], "    ")
    stacked = ["  " + " / ".join(headers[:names]), figures[0]]
    for row, line in zip(rows, figures[1:], strict=True):
        stacked += ["  " + " / ".join(row[:names]), line]
    return stacked


def _env_text(env: dict[str, Any]) -> str:
    if env.get("bandit"):
        means = ", ".join(f"{mean:g}" for mean in env["kwargs"].get("means", []))
        return f"{env['bandit']} bandit [{means}]"
    kwargs = ", ".join(f"{key}={value}" for key, value in env.get("kwargs", {}).items())
    return f"{env['id']}" + (f" ({kwargs})" if kwargs else "")


def _heading(grid: str, cells: list[_Cell]) -> list[str]:
    """``grid: env, budget; mean [95% bootstrap interval over N seeds]`` (two lines if long)."""
    first = cells[0].runs[0]["config"]
    budget = first["budget"]
    seeds = max(len(cell.runs) for cell in cells)
    finished = min(len(cell.finished) for cell in cells)
    parts = [] if len({cell.env["label"] for cell in cells}) > 1 else [_env_text(cells[0].env)]
    if budget is not None:
        parts.append(f"{budget['amount']} {budget['unit']}")
    if finished < seeds:
        parts.append(f"at least {finished} of {seeds} seeds finished")
    if seeds == 1:
        return [f"{grid}: {', '.join([*parts, '1 seed'])}"]
    head, note = f"{grid}: {', '.join(parts)}", f"mean [{interval_name(seeds, 'seed')}]"
    return [f"{head}; {note}"] if len(head) + len(note) + 2 <= WIDTH else [head, f"    {note}"]


def _grid_lines(store: ResultsStore, grid: str, cells: list[_Cell]) -> tuple[list[str], set[str]]:
    lines, kinds = _heading(grid, cells), set[str]()
    several_envs = len({cell.env["label"] for cell in cells}) > 1
    for kind in ("solver", "mdp", "bandit"):
        group = [cell for cell in cells if LEARNERS[cell.learner].kind == kind and cell.finished]
        tables: dict[tuple[str, ...], list[list[str]]] = {}
        for cell in group:
            headers, row = _ROWS[kind](store, cell)
            if several_envs:
                headers, row = ["env", *headers], [cell.env["label"], *row]
            tables.setdefault(tuple(headers), []).append(row)
        for columns, rows in tables.items():
            lines += _table(list(columns), rows, 2 if several_envs else 1)
        if group:
            kinds.add(kind)
    return lines, kinds


def experiment_summary(store_path: str | Path) -> list[str]:
    """The summary's lines: a section per grid, then what the columns mean."""
    with ResultsStore(store_path) as store:
        cells = _cells(store)
        if not any(cell.finished for cell in cells):
            return ["no run has finished: no results to show"]
        lines, kinds = ["final figures (mean over the finished seeds):"], set()
        grids: dict[str, list[_Cell]] = {}
        for cell in cells:
            grids.setdefault(cell.grid, []).append(cell)
        for grid, members in grids.items():
            section, grid_kinds = _grid_lines(store, grid, members)
            lines += section
            kinds |= grid_kinds
    for kind in ("solver", "mdp", "bandit"):
        if kind in kinds:
            lines += textwrap.wrap(_LEGENDS[kind], WIDTH, subsequent_indent="  ")
    return lines
