"""The experiment report: one self-contained report.html and its PNG figures, from the store.

The page reads top to bottom: the experiment's name and description (from the experiment
file stored with its runs), how to read its intervals and returns, then one section per grid
with the grid's description, a short summary generated from the results (which learner
became epsilon-optimal first and when, the final values against V*(s0), regret against the
Lai-Robbins bound), one table per kind of row (exact solutions, MDP learners, bandit agents)
holding only the columns that apply and each row's settings, and its figures, one
sub-section per environment when the grid has several. Per grid and environment, where the
data exist, ``<grid>--<env>--<name>.png`` is written beside report.html:

- ``greedy``: the greedy policy's undiscounted return (Monte Carlo) over learning;
- ``policy-value``: its exact discounted value V^pi(s0), beside V*(s0);
- ``gap`` and ``value-error``: V*(s0) - V^pi(s0) and ||Q - Q*||, exactly;
- ``rollout``: the undiscounted return of each episode while learning;
- ``regret``: bandit regret on logarithmic axes, beside the Lai-Robbins asymptotic bound;
- ``values``: state values and policies, on the grid or as a strip of cells (the hallway).

Every interval is the 95% bootstrap interval over seeds of
:mod:`~rlcore.experiments.figures` (the command line's, with the same numbers), which stays
inside the range a metric can take. The page embeds every figure as a base64 PNG; what tests
read (the figure names, whether every image loaded, the page's width) lives in ``data-``
attributes, never in the visible text.
"""

from __future__ import annotations

import base64
import html
import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlcore.evaluation.diagnostics import GAP, POLICY_VALUE, VALUE_ERROR
from rlcore.experiments.experiment_file import experiment_descriptions
from rlcore.experiments.figures import (
    BOUND_LABEL,
    INTERVAL_NAME,
    Bounds,
    Curve,
    ValuePanel,
    coinciding,
    curve_figure,
    interval_name,
    policy_cells,
    regret_figure,
    value_figure,
)
from rlcore.experiments.findings import (
    KINDS,
    MAP_LETTERS,
    STRIP_STATES,
    EnvInfo,
    Group,
    Metrics,
    bandit_summary,
    count_text,
    env_info,
    every_text,
    exact_summary,
    gamma_of,
    learner_summary,
    load_groups,
    number_text,
    optimal_values,
    summary_row,
    words,
)
from rlcore.experiments.runs import (
    EPISODE_RETURN,
    GREEDY_RETURN,
    REGRET,
)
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
    """One row per (grid, env, learner): ``grid``, ``kind``, ``env``, ``learner``,
    ``settings``, ``seeds`` and the columns of its kind's table, as the page shows them."""


@dataclass
class _Figure:
    """One figure of the page: its file name, the matplotlib figure, caption and alt text."""

    name: str
    figure: Any
    caption: str
    alt: str
    png: bytes = b""


def _lines(curves: Sequence[Curve]) -> str:
    counts = {curve.values.shape[0] for curve in curves}
    if max(counts) < 2:
        return "Each line is one seed's run."
    count = counts.pop() if len(counts) == 1 else None
    return f"Lines are means over seeds, shaded bands the {interval_name(count)}."


def _coincide(curves: Sequence[Curve]) -> str:
    groups = coinciding(curves)
    return "".join(f" The curves of {words(group)} coincide." for group in groups)


_CurveSpec = tuple[str, str, str, str, Bounds | None, list[tuple[float, str]]]


def _curve_specs(
    metrics: Metrics, learners: Sequence[Group], info: EnvInfo
) -> list[_CurveSpec]:
    """(metric, file suffix, y label, caption, bounds, reference lines) of each curve figure."""
    measure, unit = learners[0].measure, learners[0].unit or "steps"
    every = every_text(measure["eval_every"], unit)
    gammas = words(sorted({number_text(gamma_of(g)) for g in learners}))
    optimal = sorted({round(float(np.nanmean(optimal_values(metrics, group))), 9)
                      for group in learners if metrics.rows(group.first, GAP)})
    epsilon = measure["epsilon"]
    return [
        (GREEDY_RETURN, "greedy", "greedy return, undiscounted",
         f"The undiscounted return of each learner's greedy policy, averaged over "
         f"{count_text(measure['eval_episodes'], 'Monte Carlo episode')} of at most "
         f"{count_text(measure['eval_max_steps'], 'step')}, {every}.", info.return_bounds, []),
        (POLICY_VALUE, "policy-value", "V^π(s0) of the greedy policy, discounted",
         f"The exact discounted value V^π(s0) (γ = {gammas}) of each learner's greedy policy, "
         f"computed from the model {every}, beside V*(s0) (dashed): a learner can approach "
         "V*(s0) but never exceed it.", None, [(v, f"V*(s0) = {number_text(v)}") for v in optimal]),
        (GAP, "gap", "exact gap V*(s0) − V^π(s0)",
         f"The exact gap V*(s0) − V^π(s0) of each learner's greedy policy, {every}; a policy "
         f"is {epsilon:g}-optimal when its gap is at most {epsilon:g}.", (0.0, None), []),
        (VALUE_ERROR, "value-error", "||Q − Q*||∞",
         f"The largest error of the learned Q-values against Q* over non-terminal states, "
         f"{every}.", (0.0, None), []),
        (EPISODE_RETURN, "rollout", "episode return while learning, undiscounted",
         "The undiscounted return of each episode while learning (the reward earned while "
         "exploring), as a moving average over a twentieth of the episodes.",
         info.return_bounds, []),
    ]


def _curve_figures(
    metrics: Metrics, prefix: str, title: str, groups: Sequence[Group], info: EnvInfo
) -> list[_Figure]:
    """The learners' curves: greedy return, V^pi(s0), gap, ||Q - Q*||, return while learning."""
    learners = [g for g in groups if g.kind == "mdp"]
    if not learners:
        return []
    episodes = learners[0].unit == "episodes"
    xlabel = "episode" if episodes else "step"
    figures = []
    for name, suffix, ylabel, caption, bounds, lines in _curve_specs(metrics, learners, info):
        curves = metrics.curves(learners, name, episodes, smooth=name == EPISODE_RETURN)
        if not curves:
            continue
        figure = curve_figure(curves, title=f"{title}: {ylabel}", xlabel=xlabel, ylabel=ylabel,
                              bounds=bounds, references=lines)
        text = f"{caption} {_lines(curves)}{_coincide(curves)}"
        figures.append(_Figure(f"{prefix}--{suffix}", figure, text, f"{ylabel} against {xlabel}"))
    return figures


def _regret_figure(
    metrics: Metrics, prefix: str, title: str, groups: Sequence[Group], info: EnvInfo
) -> list[_Figure]:
    from rlcore.bandits import lai_robbins_bound

    curves = metrics.curves([g for g in groups if g.kind == "bandit"], REGRET, False)
    if not curves:
        return []
    result = groups[0].first["result"] or {}
    bound = None
    if result.get("lai_robbins") is not None:
        start = max(2.0, min(float(curve.x[0]) for curve in curves))
        x = np.unique(np.geomspace(start, float(curves[0].x[-1]), 100).astype(int))
        bound = (x, np.array([lai_robbins_bound(result["means"], int(t)) for t in x]))
    figure = regret_figure(curves, bound, title=f"{title}: regret")
    axes = "axes" if figure.axes[0].get_yscale() == "log" else "round axis"
    caption = (f"Cumulative expected regret of each agent on {info.title}, on a logarithmic "
               f"{axes}. {_lines(curves)}")
    if bound is not None:
        caption += (f" The dashed curve is the {BOUND_LABEL}: it holds as the horizon grows "
                    "without limit, so at a finite horizon an agent's regret can lie below it.")
    return [_Figure(f"{prefix}--regret", figure, caption + _coincide(curves),
                    "cumulative regret against the round")]


def _value_panels(groups: Sequence[Group], first: dict[str, Any]) -> tuple[list[ValuePanel], str]:
    """The exact solution's panel (one per solver when they disagree), then each learner's.

    Also the sentence saying which panels are the same (solvers that agree, learners that
    found V* and the optimal policy).
    """
    optimal = np.array(first["optimal_values"]), np.array(first["optimal_policy"])

    def same(values: Any, policy: Any) -> bool:
        return bool(np.allclose(values, optimal[0], atol=1e-6)
                    and np.array_equal(policy, optimal[1]))

    solvers = [g for g in groups if g.kind == "solver"]
    agree = all(same(g.first["result"]["optimal_values"], g.first["result"]["optimal_policy"])
                for g in solvers)
    panels = [ValuePanel("V* and the optimal policy", *optimal)]
    notes = []
    if len(solvers) > 1 and agree:
        notes.append(f"The solvers ({words([g.label for g in solvers])}) find the same V* "
                     "(within 1e-6) and the same policy, so one panel shows them all.")
    elif len(solvers) > 1:
        panels = [ValuePanel(f"{g.label}: V* and its policy",
                             np.array(g.first["result"]["optimal_values"]),
                             np.array(g.first["result"]["optimal_policy"])) for g in solvers]
    matching = []
    for group in groups:
        result = group.first["result"] or {}
        values = np.array(result.get("values", []), dtype=float)
        if group.kind == "mdp" and values.size and np.all(np.isfinite(values)):
            panels.append(ValuePanel(f"{group.label} (first seed)", values,
                                     np.array(result["policy"])))
            if same(values, result["policy"]):
                matching.append(group.label)
    if matching:
        one = len(matching) == 1
        notes.append(f"The panel{'' if one else 's'} of {words(matching)} coincide"
                     f"{'s' if one else ''} with the exact one: learned values equal to V* "
                     "within 1e-6, and the optimal policy.")
    return panels, " ".join(notes)


def _value_figure(
    prefix: str, title: str, groups: Sequence[Group], info: EnvInfo
) -> list[_Figure]:
    first = next((g.first["result"] for g in groups if g.first["result"]), None)
    if not first or "optimal_values" not in first:
        return []
    states = len(first["optimal_values"])
    shape = tuple(first["grid_shape"]) if first.get("grid_shape") else (1, states)
    if shape[0] == 1 and states > STRIP_STATES:
        return []
    panels, notes = _value_panels(groups, first)
    terminal = np.array(first["terminal"], dtype=bool)
    labels = info.terminal_labels if info.terminal_labels else None
    arrows = info.arrows or tuple(str(a) for a in range(max(first["optimal_policy"]) + 1))
    strip = shape[0] == 1
    figure = value_figure(panels, (int(shape[0]), int(shape[1])), terminal, arrows,
                          title=f"{title}: state values and policies",
                          terminal_labels=labels, state_names=info.state_names if strip else None)
    letters = sorted({labels[s] for s in np.flatnonzero(terminal)} if labels else set())
    marks = words([f"{m} {MAP_LETTERS[m]}" for m in letters if m in MAP_LETTERS])
    actions = words([f"{arrow} {word}" for arrow, word in zip(arrows, _action_words(arrows),
                                                               strict=True)])
    if marks:
        marks = f"; terminal cells show their map letter, {marks}"
    elif labels:
        marks = f"; terminal states show their name ({words(letters)})"
    caption = ("State values (colour and number) with the policy's action in each cell "
               f"({actions}){marks}.")
    if len(panels) > 1:
        caption += (" The first panel is the exact solution; the others show each learner's "
                    "max_a Q and greedy policy at the end of its first seed.")
    cells = policy_cells(panels[0].policy, terminal, arrows, labels)
    rows = [" ".join(cells[i : i + shape[1]]) for i in range(0, len(cells), shape[1])]
    return [_Figure(f"{prefix}--values", figure, f"{caption} {notes}".strip(),
                    "The optimal policy, row by row: " + " / ".join(rows))]


def _action_words(arrows: Sequence[str]) -> list[str]:
    names = {"<": "left", ">": "right", "^": "up", "v": "down"}
    return [names.get(arrow, f"action {i}") for i, arrow in enumerate(arrows)]


# -- the page -------------------------------------------------------------------------------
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
        experiments = store.connection.execute(
            "SELECT name, spec FROM experiments ORDER BY id"
        ).fetchall()
        statuses = [run["status"] for run in store.runs()]
        page = _Page(target, Metrics(store))
        about, grid_about = "", dict[str, str]()
        for _, text in experiments:
            described, grids = experiment_descriptions(text or "")
            about, grid_about = about or described, {**grids, **grid_about}
        for number, (grid, envs) in enumerate(load_groups(store).items(), start=1):
            page.grid(number, grid, grid_about.get(grid, ""), envs)
    finally:
        store.close()
    name = ", ".join(str(n) for n, _ in experiments) or folder.name
    html_path = target / "report.html"
    html_path.write_text(page.html(name, about, statuses), encoding="utf-8")
    return Report(html_path, tuple(page.written), tuple(page.summary))


class _Page:
    """The page's parts, built grid by grid; the PNGs are written as they are drawn."""

    def __init__(self, target: Path, metrics: Metrics) -> None:
        self.target, self.metrics = target, metrics
        self.parts: list[str] = []
        self.contents: list[tuple[str, str]] = []
        self.summary: list[dict[str, str]] = []
        self.written: list[Path] = []
        self.figures = 0
        self.tables = 0

    def grid(self, number: int, grid: str, about: str, envs: dict[str, list[Group]]) -> None:
        """One grid's section: description, summary, tables, then the figures of each env."""
        anchor = f"grid-{number}"
        self.contents.append((anchor, grid))
        infos = {env: env_info(groups[0].first["config"]["env"]) for env, groups in envs.items()}
        rows = [(g, summary_row(self.metrics, g, infos[env]))
                for env, groups in envs.items() for g in groups]
        self.summary.extend(row for _, row in rows)
        parts = [f"<section id='{anchor}' data-grid='{html.escape(grid)}'>",
                 f"<h2>{number}. {html.escape(grid)}</h2>"]
        if about:
            parts.append(f"<p class='about'>{html.escape(about)}</p>")
        parts.append(f"<p class='summary'>{html.escape(self._overview(envs, infos))}</p>")
        for kind, title in KINDS.items():
            kind_rows = [row for group, row in rows if group.kind == kind]
            if kind_rows:
                parts.append(self._table(title, grid, kind_rows, multiple=len(envs) > 1))
        for env, groups in envs.items():
            figures = [self._figure_html(f) for f in self._figures(grid, env, groups, infos[env])]
            if len(envs) > 1:
                figures = [f"<section class='env' data-env='{html.escape(env)}'>"
                           f"<h3>{html.escape(env)}: {html.escape(infos[env].title)}</h3>",
                           *figures, "</section>"]
            parts.extend(figures)
        self.parts.extend([*parts, "</section>"])

    def _overview(self, envs: dict[str, list[Group]], infos: dict[str, EnvInfo]) -> str:
        """The grid's generated summary: what ran, then what each environment's runs show."""
        first = next(iter(envs.values()))[0]
        budget = first.first["config"]["budget"]
        sentences = []
        if budget is not None:
            sentences.append(f"Each learner ran {count_text(len(first.runs), 'seed')} of "
                             f"{budget['amount']:,} {budget['unit']}.")
        for env, groups in envs.items():
            where = f"On {env}" if len(envs) > 1 else f"On {infos[env].title}"
            solvers = [g for g in groups if g.kind == "solver"]
            bandits = [g for g in groups if g.kind == "bandit"]
            sentences.extend(text for text in (
                exact_summary(where, solvers, self.metrics) if solvers else "",
                learner_summary(where, groups, self.metrics),
                bandit_summary(where, bandits, self.metrics) if bandits else "",
            ) if text)
        return " ".join(sentences)

    def _figures(self, grid: str, env: str, groups: list[Group], info: EnvInfo) -> list[_Figure]:
        prefix, title = f"{grid}--{env}", env if env == grid else f"{grid}, {env}"
        figures = [
            *_curve_figures(self.metrics, prefix, title, groups, info),
            *_regret_figure(self.metrics, prefix, title, groups, info),
            *_value_figure(prefix, title, groups, info),
        ]
        for figure in figures:
            buffer = io.BytesIO()
            figure.figure.savefig(buffer, format="png")
            path = self.target / f"{figure.name}.png"
            path.write_bytes(buffer.getvalue())
            self.written.append(path)
            figure.png = buffer.getvalue()
        return figures

    def _figure_html(self, figure: _Figure) -> str:
        self.figures += 1
        encoded = base64.b64encode(figure.png).decode("ascii")
        name = html.escape(figure.name)
        return (f"<figure data-name='{name}'><img alt='{html.escape(figure.alt)}' "
                f"data-name='{name}' src='data:image/png;base64,{encoded}'>"
                f"<figcaption>Figure {self.figures}. {html.escape(figure.caption)}"
                "</figcaption></figure>")

    def _table(self, title: str, grid: str, rows: list[dict[str, str]], *, multiple: bool) -> str:
        """One kind's table: only the columns some row fills; learner, seeds and settings first."""
        self.tables += 1
        hidden = {"grid", "kind", "learner", "settings", "all settings", "env", "seeds"}
        columns: list[str] = []
        for row in rows:
            columns.extend(k for k in row if k not in hidden and k not in columns)
        head = (["environment"] if multiple else []) + ["learner", *columns]
        body = []
        for row in rows:
            cells = [f"<td>{html.escape(row['env'])}</td>"] if multiple else []
            settings = "".join(f"<span>{html.escape(item)}</span>"
                               for item in row["settings"].split(", "))
            seeds = "" if row["kind"] == "solver" else count_text(int(row["seeds"]), "seed")
            every = html.escape(f"all settings: {row.get('all settings') or 'none'}", quote=True)
            cells.append(f"<td class='learner' title='{every}'>"
                         f"<b>{html.escape(row['learner'])}</b>"
                         f"<span class='seeds'>{seeds}</span>"
                         f"<span class='settings'>{settings}</span></td>")
            cells.extend(f"<td>{_cell(row.get(c, ''))}</td>" for c in columns)
            body.append("<tr>" + "".join(cells) + "</tr>")
        caption = f"Table {self.tables}. {title} in the {grid} grid: "
        if all(row["seeds"] == "1" for row in rows):
            caption += "each row is one run; "
        else:
            caption += (f"each number is a mean over the row's seeds, with the {INTERVAL_NAME} "
                        "over those seeds in brackets; ")
        caption += "under each name, the settings that differ from its defaults."
        return (f"<table data-kind='{html.escape(title)}'><caption>{html.escape(caption)}"
                "</caption><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head)
                + "</tr></thead><tbody>" + "".join(body) + "</tbody></table>")

    def html(self, title: str, about: str, statuses: Sequence[str]) -> str:
        """The whole page."""
        counts = {status: statuses.count(status) for status in sorted(set(statuses))}
        state = words([f"{count} {status}" for status, count in counts.items()] or ["none"])
        failed = " (rlcore report FOLDER --errors lists the failures)" if "failed" in counts else ""
        contents = "".join(f"<li><a href='#{a}'>{html.escape(t)}</a></li>"
                           for a, t in self.contents)
        head = [
            "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
            "<meta name='viewport' content='width=device-width, initial-scale=1'>",
            f"<title>rlcore report: {html.escape(title)}</title><style>{_STYLE}</style></head>",
            "<body data-report-status='loading'>",
            f"<h1>rlcore report: {html.escape(title)}</h1>",
            f"<p class='about'>{html.escape(about)}</p>" if about else "",
            f"<p>Runs: {html.escape(state)}{failed}.</p><p>{_READING}</p>",
            f"<nav><ol>{contents}</ol></nav>",
        ]
        return "\n".join([*head, *self.parts, f"<script>{_SCRIPT}</script></body></html>"])


def _cell(text: str) -> str:
    match = re.fullmatch(r"(.*?) (\[[^\]]*\])(.*)", text)
    if match is None:
        return html.escape(text)
    mean, interval, rest = (html.escape(part) for part in match.groups())
    return f"{mean}<span class='ci'>{interval}{rest}</span>"


_READING = (
    f"How to read it: every number over seeds is a mean, and every bracketed pair and every "
    f"shaded band the {INTERVAL_NAME} over those seeds (scipy.stats.bootstrap, percentile "
    "method), so it stays within the values the seeds reached. Returns are undiscounted sums "
    "of rewards (what an episode earned); V^π(s0) and V*(s0) are the exact discounted values "
    "of the greedy and the optimal policy from the start state, computed from the model, so "
    "an undiscounted return can exceed V*(s0) while V^π(s0) never does."
)

_STYLE = (
    "body{font-family:sans-serif;margin:1em auto;max-width:52em;padding:0 1em;line-height:1.4}"
    "table{border-collapse:collapse;font-size:0.8em;margin:1em 0;width:100%}"
    "caption{text-align:left;font-size:1.1em;margin-bottom:0.3em}"
    "td,th{border:1px solid #ccc;padding:3px 5px;text-align:left;vertical-align:top}"
    "th{background:#f4f4f4;font-weight:normal}.ci,.seeds,.settings{display:block;color:#555;"
    "font-size:0.9em}.settings span{display:inline-block;margin-right:0.5em}"
    "td.learner{min-width:9em}figure{margin:1.5em 0}img{max-width:100%;height:auto}"
    "figcaption{font-size:0.9em;max-width:640px}.summary{background:#f6f8fa;padding:0.5em}"
)

_SCRIPT = """
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var bad = images.filter(function (img) { return !(img.complete && img.naturalWidth > 0); });
  var body = document.body;
  body.setAttribute('data-images', String(images.length));
  body.setAttribute('data-broken', String(bad.length));
  body.setAttribute('data-page-width', String(document.documentElement.scrollWidth));
  body.setAttribute('data-window-width', String(document.documentElement.clientWidth));
  body.setAttribute('data-report-status', bad.length === 0 ? 'ok' : 'broken');
});
"""
