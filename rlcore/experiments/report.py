"""The experiment report: PNG figures and one self-contained report.html, from the store.

For every grid and environment :func:`write_report` draws, where the data exist:

- ``<grid>--<env>--greedy.png``: greedy (Monte Carlo) return over learning, mean and 95% band;
- ``<grid>--<env>--rollout.png``: the reward earned while learning (episode returns);
- ``<grid>--<env>--gap.png`` and ``--value-error.png``: the exact gap V*(s0) - V^pi(s0) and
  ||Q - Q*|| where the model is known;
- ``<grid>--<env>--regret.png``: bandit regret beside the Lai-Robbins bound;
- ``<grid>--<env>--values.png``: value heatmaps with policy arrows for grid envs;

and a summary table: final performance with confidence intervals, steps to
epsilon-optimal, wall time. The HTML embeds every figure as base64 PNG, so it is one file.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlcore.evaluation.diagnostics import GAP, VALUE_ERROR
from rlcore.experiments.figures import (
    Curve,
    common_grid,
    confidence_interval,
    curve_figure,
    regret_figure,
    value_figure,
)
from rlcore.experiments.runs import EPISODE_RETURN, GREEDY_RETURN, REGRET
from rlcore.experiments.store import STORE_NAME, ResultsStore

__all__ = ["Report", "write_report"]


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote."""

    html: Path
    """The self-contained report.html."""
    figures: tuple[Path, ...]
    """The PNG files beside it."""
    summary: tuple[dict[str, str], ...]
    """The summary table's rows."""


@dataclass
class _Group:
    """The finished runs of one (grid, env, learner label) cell."""

    grid: str
    env: str
    label: str
    runs: list[dict[str, Any]] = field(default_factory=list)


def _load_groups(store: ResultsStore) -> dict[tuple[str, str], list[_Group]]:
    """Finished runs grouped by (grid, env), then by learner label, in run order."""
    panels: dict[tuple[str, str], dict[str, _Group]] = defaultdict(dict)
    for run in store.runs():
        if run["status"] != "finished":
            continue
        config = run["config"]
        grid, env, label = config["grid"], config["env"]["label"], config["label"]
        group = panels[(grid, env)].setdefault(label, _Group(grid, env, label))
        group.runs.append(run)
    return {key: list(value.values()) for key, value in panels.items()}


def _series(
    store: ResultsStore, run: dict[str, Any], name: str, by_episode: bool
) -> tuple[np.ndarray, np.ndarray]:
    rows = store.metric_rows(run["id"], name)
    x = np.array([(episode if by_episode else step) or 0 for step, episode, _ in rows], dtype=float)
    return x, np.array([value for _, _, value in rows], dtype=float)


def _curves(
    store: ResultsStore, groups: Sequence[_Group], name: str, by_episode: bool, smooth: bool = False
) -> list[Curve]:
    curves = []
    for group in groups:
        series = [_series(store, run, name, by_episode) for run in group.runs]
        series = [item for item in series if item[0].size]
        if not series:
            continue
        window = max(1, min(item[1].size for item in series) // 20) if smooth else 1
        x, values = common_grid(series, smooth=window)
        if x.size:
            curves.append(Curve(group.label, x, values))
    return curves


def _first_below(store: ResultsStore, run: dict[str, Any], epsilon: float) -> int | None:
    for step, _, value in store.metric_rows(run["id"], GAP):
        if value <= epsilon:
            return step
    return None


def _successes_before(
    store: ResultsStore, run: dict[str, Any], threshold: float, step: int | None
) -> int:
    rows = store.metric_rows(run["id"], EPISODE_RETURN)
    return sum(
        1 for s, _, value in rows if value >= threshold and (step is None or (s or 0) <= step)
    )


def _last(store: ResultsStore, run: dict[str, Any], name: str) -> float:
    rows = store.metric_rows(run["id"], name)
    return rows[-1][2] if rows else math.nan


def _format(mean: float, half: float) -> str:
    if not math.isfinite(mean):
        return ""
    return f"{mean:.4g} ± {half:.2g}" if half else f"{mean:.4g}"


def _summary_row(store: ResultsStore, group: _Group) -> dict[str, str]:
    runs = group.runs
    measure = runs[0]["config"]["measure"]
    row = {"grid": group.grid, "env": group.env, "learner": group.label, "seeds": str(len(runs))}
    for title, name in (
        ("final greedy return", GREEDY_RETURN),
        ("final gap", GAP),
        ("final ||Q - Q*||", VALUE_ERROR),
        ("final regret", REGRET),
        ("V*(s0)", "solve/optimal_value"),
        ("solver iterations", "solve/iterations"),
    ):
        row[title] = _format(*confidence_interval([_last(store, run, name) for run in runs]))
    if any(store.metric_rows(run["id"], GAP) for run in runs):
        reached = [_first_below(store, run, measure["epsilon"]) for run in runs]
        hits = [step for step in reached if step is not None]
        label = f"steps to {measure['epsilon']:g}-optimal"
        row[label] = f"{_format(*confidence_interval(hits))} ({len(hits)}/{len(runs)} reached)"
        if measure.get("success_return") is not None:
            counts = [
                _successes_before(store, run, measure["success_return"], step)
                for run, step in zip(runs, reached, strict=True)
                if step is not None
            ]
            row["successes before epsilon-optimal"] = _format(*confidence_interval(counts))
    bounds = [run["result"].get("lai_robbins") for run in runs if run["result"]]
    if bounds and bounds[0] is not None:
        row["Lai-Robbins bound"] = f"{bounds[0]:.4g}"
    row["wall time (s)"] = _format(*confidence_interval([run["wall_time"] or 0.0 for run in runs]))
    return row


def _by_episode(groups: Sequence[_Group]) -> bool:
    budget = groups[0].runs[0]["config"]["budget"]
    return budget is not None and budget["unit"] == "episodes"


def _panel_figures(
    store: ResultsStore, grid: str, env: str, groups: Sequence[_Group]
) -> dict[str, Any]:
    """Name -> Figure for one (grid, env)."""
    figures: dict[str, Any] = {}
    episodes = _by_episode(groups)
    xlabel = "episode" if episodes else "step"
    title = f"{grid}: {env}"
    specs = (
        (GREEDY_RETURN, "greedy", "greedy return (Monte Carlo)", False),
        (EPISODE_RETURN, "rollout", "episode return while learning", True),
        (GAP, "gap", "exact gap V*(s0) - V^pi(s0)", False),
        (VALUE_ERROR, "value-error", "||Q - Q*||_inf", False),
    )
    for name, suffix, ylabel, smooth in specs:
        curves = _curves(store, groups, name, episodes and name != EPISODE_RETURN, smooth)
        if curves:
            xl = "step" if name == EPISODE_RETURN else xlabel
            figures[f"{grid}--{env}--{suffix}"] = curve_figure(
                curves,
                title=f"{title}: {ylabel}",
                xlabel=xl,
                ylabel=ylabel,
                floor=0.0 if name in (GAP, VALUE_ERROR) else None,
            )
    regret = _curves(store, groups, REGRET, False)
    if regret:
        figures[f"{grid}--{env}--regret"] = regret_figure(
            regret, _bound_curve(groups, regret), title=f"{title}: regret"
        )
    values = _value_panels(groups)
    if values is not None:
        figures[f"{grid}--{env}--values"] = value_figure(
            *values, title=f"{title}: values and policy"
        )
    return figures


def _bound_curve(
    groups: Sequence[_Group], curves: Sequence[Curve]
) -> tuple[np.ndarray, np.ndarray] | None:
    from rlcore.bandits import lai_robbins_bound

    result = groups[0].runs[0]["result"] or {}
    if result.get("lai_robbins") is None:
        return None
    x = curves[0].x
    x = x[x >= 1]
    means = result["means"]
    return x, np.array([lai_robbins_bound(means, int(t)) for t in x])


def _value_panels(groups: Sequence[_Group]) -> tuple[Any, ...] | None:
    first = next((g.runs[0]["result"] for g in groups if g.runs[0]["result"]), None)
    if not first or not first.get("grid_shape") or "optimal_values" not in first:
        return None
    panels = [
        (
            "V* and the optimal policy",
            np.array(first["optimal_values"]),
            np.array(first["optimal_policy"]),
        )
    ]
    for group in groups:
        result = group.runs[0]["result"] or {}
        values = np.array(result.get("values", []), dtype=float)
        if (
            values.size
            and np.all(np.isfinite(values))
            and group.runs[0]["learner"] not in ("value-iteration", "policy-iteration")
        ):
            panels.append((f"{group.label} (seed 0): max_a Q", values, np.array(result["policy"])))
    return (panels, tuple(first["grid_shape"]), first.get("arrows"), np.array(first["terminal"]))


def write_report(folder: str | Path, *, out: str | Path | None = None) -> Report:
    """Write the figures and report.html for the experiment in ``folder`` (into ``out``)."""
    folder = Path(folder)
    store_path = folder / STORE_NAME
    if not store_path.exists():
        raise FileNotFoundError(f"no results store {STORE_NAME} in {folder}")
    target = Path(out) if out is not None else folder
    target.mkdir(parents=True, exist_ok=True)
    store = ResultsStore(store_path)
    try:
        panels = _load_groups(store)
        summary = [_summary_row(store, g) for groups in panels.values() for g in groups]
        sections, written = [], []
        for (grid, env), groups in panels.items():
            figures = _panel_figures(store, grid, env, groups)
            images = []
            for name, figure in figures.items():
                buffer = io.BytesIO()
                figure.savefig(buffer, format="png")
                path = target / f"{name}.png"
                path.write_bytes(buffer.getvalue())
                written.append(path)
                images.append((name, buffer.getvalue()))
            sections.append((f"{grid}: {env}", images))
        names = [name for _, name in store.experiments()]
        statuses = [run["status"] for run in store.runs()]
    finally:
        store.close()
    page = _html(", ".join(names) or folder.name, summary, sections, statuses)
    html_path = target / "report.html"
    html_path.write_text(page, encoding="utf-8")
    return Report(html_path, tuple(written), tuple(summary))


_SCRIPT = """
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var bad = images.filter(function (img) { return !(img.complete && img.naturalWidth > 0); });
  var status = document.getElementById('report-status');
  status.setAttribute('data-images', String(images.length));
  status.setAttribute('data-broken', String(bad.length));
  status.textContent = bad.length === 0 ? 'report-ok ' + images.length + ' images'
                                        : 'report-broken ' + bad.length + ' images';
});
"""


def _table(rows: Sequence[dict[str, str]]) -> str:
    columns: list[str] = []
    for row in rows:
        columns.extend(key for key in row if key not in columns)
    used = [c for c in columns if any(row.get(c) for row in rows)]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in used)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(row.get(c, ''))}</td>" for c in used) + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _html(
    title: str,
    summary: Sequence[dict[str, str]],
    sections: Sequence[tuple[str, Sequence[tuple[str, bytes]]]],
    statuses: Sequence[str],
) -> str:
    counts = {status: statuses.count(status) for status in sorted(set(statuses))}
    state = ", ".join(f"{count} {status}" for status, count in counts.items())
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>rlcore report: {html.escape(title)}</title><style>",
        "body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;"
        "font-size:0.85em}td,th{border:1px solid #ccc;padding:3px 6px;text-align:left}"
        "figure{display:inline-block;margin:0.5em}img{max-width:100%}</style></head><body>",
        f"<h1>rlcore report: {html.escape(title)}</h1>",
        f"<p>Runs: {html.escape(state)}. Intervals are 95% Student-t intervals over seeds.</p>",
        "<p id='report-status'>report-loading</p><h2>Summary</h2>",
        _table(summary),
    ]
    for heading, images in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>")
        for name, data in images:
            encoded = base64.b64encode(data).decode("ascii")
            parts.append(
                f"<figure><img alt='{html.escape(name)}' data-name='{html.escape(name)}' "
                f"src='data:image/png;base64,{encoded}'><figcaption>{html.escape(name)}"
                "</figcaption></figure>"
            )
    parts.append(f"<script>{_SCRIPT}</script></body></html>")
    return "\n".join(parts)
