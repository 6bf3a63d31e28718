"""What an experiment's results say, read from its store: rows, figures and summaries.

The report (:mod:`rlcore.experiments.report`) shows these on its page: the finished runs
grouped per (grid, env, learner label) cell (:func:`load_groups`), each metric read once
(:class:`Metrics`), one row of final figures per cell (:func:`summary_row`), and the
sentences a grid's summary opens with (:func:`exact_summary`, :func:`learner_summary`,
:func:`bandit_summary`). Every interval is :mod:`rlcore.evaluation.intervals`'s.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlcore.configuration import config_to_dict
from rlcore.envs import action_arrows
from rlcore.evaluation.diagnostics import GAP, POLICY_VALUE, VALUE_ERROR
from rlcore.experiments.figures import (
    BOUND_LABEL,
    Bounds,
    Curve,
    common_grid,
    mean_interval,
)
from rlcore.experiments.registry import learner_spec
from rlcore.experiments.runs import (
    EPISODE_RETURN,
    GREEDY_RETURN,
    REGRET,
    known_model,
    make_environment,
)
from rlcore.experiments.spec import EnvSpec
from rlcore.experiments.store import ResultsStore

__all__ = [
    "KINDS",
    "MAP_LETTERS",
    "STRIP_STATES",
    "EnvInfo",
    "Group",
    "Metrics",
    "bandit_summary",
    "count_text",
    "env_info",
    "every_text",
    "exact_summary",
    "first_epsilon_optimal",
    "gamma_of",
    "learner_summary",
    "load_groups",
    "number_text",
    "optimal_values",
    "summary_row",
    "words",
]


KINDS = {"solver": "Exact solutions", "mdp": "MDP learners", "bandit": "Bandit agents"}
_ARROWS = {"left": "<", "right": ">", "up": "^", "down": "v"}
MAP_LETTERS = {"H": "a hole", "G": "the goal"}
STRIP_STATES = 12  # a model this small and not on a grid is drawn as a strip of cells


@dataclass
class Group:
    """The finished runs of one (grid, env, learner label) cell."""

    grid: str
    env: str
    label: str
    learner: str
    kind: str
    runs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def first(self) -> dict[str, Any]:
        """The cell's first run (its settings are every run's)."""
        return self.runs[0]

    @property
    def measure(self) -> dict[str, Any]:
        """The grid's measurement settings."""
        return dict(self.first["config"]["measure"])

    @property
    def unit(self) -> str | None:
        """The budget's unit (steps, episodes, rounds), or None for a solver."""
        budget = self.first["config"]["budget"]
        return None if budget is None else str(budget["unit"])


@dataclass(frozen=True)
class EnvInfo:
    """What the page says about one environment: its name, cells and the range of rewards."""

    title: str
    terminal_labels: tuple[str, ...] | None = None
    state_names: tuple[str, ...] | None = None
    arrows: tuple[str, ...] = ()
    return_bounds: Bounds | None = None


class Metrics:
    """Metric rows of finished runs, each read from the store once."""

    def __init__(self, store: ResultsStore) -> None:
        self.store = store
        self.cache: dict[tuple[int, str], list[tuple[int | None, int | None, float]]] = {}

    def rows(self, run: dict[str, Any], name: str) -> list[tuple[int | None, int | None, float]]:
        """(step, episode, value) of metric ``name`` of ``run``."""
        key = (int(run["id"]), name)
        if key not in self.cache:
            self.cache[key] = self.store.metric_rows(key[0], name)
        return self.cache[key]

    def last(self, run: dict[str, Any], name: str) -> float:
        """The last value of metric ``name`` of ``run`` (NaN if none)."""
        rows = self.rows(run, name)
        return rows[-1][2] if rows else math.nan

    def lasts(self, group: Group, name: str) -> list[float]:
        """The last value of metric ``name`` of every run of ``group``."""
        return [self.last(run, name) for run in group.runs]

    def curves(
        self, groups: Sequence[Group], name: str, by_episode: bool, smooth: bool = False
    ) -> list[Curve]:
        """One curve per group of metric ``name`` over steps (or episodes), on a common grid."""
        curves = []
        for group in groups:
            series = []
            for run in group.runs:
                rows = self.rows(run, name)
                steps = [(episode if by_episode else step) or 0 for step, episode, _ in rows]
                series.append((np.array(steps, dtype=float), np.array([v for *_, v in rows])))
            series = [item for item in series if item[0].size]
            if not series:
                continue
            window = max(1, min(item[1].size for item in series) // 20) if smooth else 1
            x, values = common_grid(series, smooth=window)
            if x.size:
                curves.append(Curve(group.label, x, values))
        return curves


# -- numbers as the page shows them ---------------------------------------------------------
def number_text(value: float) -> str:
    """Three significant digits, as the command line prints figures (``rlcore.cli.intervals``)."""
    if not math.isfinite(value):
        return "n/a"
    size = abs(value)
    if value == 0:
        return "0"
    if size >= 1e6:
        return f"{value:.3e}"
    if size >= 1e3:
        return f"{value:.0f}"
    return f"{value:.2e}" if size < 1e-3 else f"{value:.3g}"


def _interval(samples: Sequence[float], bounds: Bounds | None = None) -> str:
    mean, low, high = mean_interval(samples, bounds=bounds)
    if not math.isfinite(mean):
        return ""
    if low == high:
        return number_text(mean)
    return f"{number_text(mean)} [{number_text(low)}, {number_text(high)}]"


def count_text(number: int, noun: str) -> str:
    """``1 seed``, ``10 seeds``."""
    return f"{number:,} {noun}" if number == 1 else f"{number:,} {noun}s"


def every_text(number: int, unit: str) -> str:
    """``after every episode``, ``every 1,000 steps``."""
    return f"after every {unit.rstrip('s')}" if number == 1 else f"every {number:,} {unit}"


def words(items: Sequence[str]) -> str:
    """``"a, b and c"``."""
    items = list(items)
    if not items:
        return ""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _settings(run: dict[str, Any]) -> tuple[str, str]:
    """(the settings that differ from the learner's defaults, all of them), as ``k=v, ...``."""
    config = run["config"]["config"]
    try:
        defaults = config_to_dict(learner_spec(run["learner"]).config_type())
    except (TypeError, ValueError):
        defaults = {}
    shown = {key: json.dumps(value) for key, value in config.items()}
    differ = [f"{k}={v}" for k, v in shown.items() if json.dumps(defaults.get(k)) != v]
    return ", ".join(differ) or "defaults", ", ".join(f"{k}={v}" for k, v in shown.items())


# -- loading --------------------------------------------------------------------------------
def _kind(learner: str) -> str:
    try:
        return learner_spec(learner).kind
    except ValueError:  # a learner this rlcore no longer knows: judged by its metrics
        return "mdp"


def load_groups(store: ResultsStore) -> dict[str, dict[str, list[Group]]]:
    """Finished runs by grid, then env, then learner label, in run order."""
    cells: dict[str, dict[str, dict[str, Group]]] = defaultdict(lambda: defaultdict(dict))
    for run in store.runs():
        if run["status"] != "finished":
            continue
        config = run["config"]
        grid, env, label = config["grid"], config["env"]["label"], config["label"]
        learner = config["learner"]
        by_label = cells[grid][env]
        group = by_label.setdefault(label, Group(grid, env, label, learner, _kind(learner)))
        group.runs.append(run)
    return {
        grid: {env: list(groups.values()) for env, groups in envs.items()}
        for grid, envs in cells.items()
    }


def env_info(env: dict[str, Any]) -> EnvInfo:
    """The environment's title, map letters, state names and arrows, from the env itself."""
    spec = EnvSpec(**env)
    if spec.bandit is not None:
        means = ", ".join(number_text(m) for m in spec.kwargs.get("means", []))
        std = spec.kwargs.get("std")
        spread = "" if std is None else f" and standard deviation {number_text(std)}"
        return EnvInfo(f"{spec.bandit.capitalize()} arms with means {means}{spread}")
    kwargs = ", ".join(f"{k} = {json.dumps(v)}" for k, v in spec.kwargs.items())
    title = f"{spec.id} ({kwargs})" if kwargs else str(spec.id)
    if spec.num_envs is not None:
        title += f", trained on a vector env of {spec.num_envs}"
    try:
        made = make_environment(spec)
    except (ValueError, TypeError, ImportError):
        return EnvInfo(title)
    model = known_model(made)
    desc = getattr(made.unwrapped, "desc", None)
    labels = None
    if desc is not None:
        labels = tuple(c.decode() if isinstance(c, bytes) else str(c) for c in np.ravel(desc))
    elif model is not None and model.state_names:
        labels = tuple(model.state_names)
    arrows = action_arrows(made)
    if arrows is None and model is not None and model.action_names:
        arrows = tuple(_ARROWS.get(name, name) for name in model.action_names)
    bounds = (0.0, None) if model is not None and float(np.min(model.rewards)) >= 0 else None
    names = tuple(model.state_names) if model is not None and model.state_names else None
    return EnvInfo(title, labels, names, tuple(arrows or ()), bounds)


# -- the tables -----------------------------------------------------------------------------
def first_epsilon_optimal(
    run: dict[str, Any],
    gaps: Sequence[tuple[int | None, int | None, float]],
    episodes: Callable[[], Sequence[tuple[int | None, int | None, float]]],
) -> tuple[int, int] | None:
    """(step, episodes finished by then) of ``run``'s first epsilon-optimal policy, or None.

    The run's own ``first_epsilon_optimal_step`` (its result), exact to the step where the
    learner logs its greedy policy's changes (:class:`~rlcore.evaluation.ExactDiagnostics`);
    for a run that has none, the first of its ``gaps`` rows at most its measure's epsilon.
    ``episodes()`` gives the run's episode rows, read only when needed.
    """
    result = run.get("result") or {}
    if "first_epsilon_optimal_step" in result:
        step = result["first_epsilon_optimal_step"]
        if step is None:
            return None
        finished = sum(1 for end, _, _ in episodes() if (end or 0) <= step)
        return int(step), finished
    epsilon = run["config"]["measure"]["epsilon"]
    for step, episode, value in gaps:
        if value <= epsilon:
            return step or 0, episode or 0
    return None


def _ever_below(metrics: Metrics, run: dict[str, Any]) -> tuple[int, int] | None:
    """:func:`first_epsilon_optimal` of ``run``, from the metrics read once."""
    return first_epsilon_optimal(
        run, metrics.rows(run, GAP), lambda: metrics.rows(run, EPISODE_RETURN)
    )


def _reached(metrics: Metrics, group: Group) -> list[float]:
    """Each seed's first epsilon-optimal step (episode for episode budgets), NaN if never."""
    index = 1 if group.unit == "episodes" else 0
    hits = [_ever_below(metrics, run) for run in group.runs]
    return [math.nan if hit is None else float(hit[index]) for hit in hits]


def _solver_row(metrics: Metrics, group: Group) -> dict[str, str]:
    gamma = float((group.first["result"] or {}).get("gamma", math.nan))
    converged = metrics.lasts(group, "solve/converged")
    value = _interval(metrics.lasts(group, "solve/optimal_value"))
    return {
        "V*(s0), discounted": f"{value} at γ = {number_text(gamma)}",
        "iterations": _interval(metrics.lasts(group, "solve/iterations")),
        "converged": "yes" if all(c == 1.0 for c in converged) else "no",
    }


def _learner_row(metrics: Metrics, group: Group, info: EnvInfo) -> dict[str, str]:
    measure, unit = group.measure, group.unit or "steps"
    values, gaps = metrics.lasts(group, POLICY_VALUE), metrics.lasts(group, GAP)
    reached = _reached(metrics, group)
    hits = [step for step in reached if math.isfinite(step)]
    row = {
        "final greedy return, undiscounted (Monte Carlo)": _interval(
            metrics.lasts(group, GREEDY_RETURN), info.return_bounds
        ),
        "final V^π(s0), discounted (exact)": _interval(values),
        "V*(s0), discounted": _interval(optimal_values(metrics, group)),
    }
    if row["V*(s0), discounted"]:
        row["V*(s0), discounted"] += f" at γ = {number_text(gamma_of(group))}"
    if any(math.isfinite(g) for g in gaps):
        when = "episode" if unit == "episodes" else "step"
        text = _interval(hits, (0.0, None)) or "never"
        row[f"first {measure['epsilon']:g}-optimal {when}"] = (
            f"{text} ({len(hits)} of {len(reached)} seeds)"
        )
        if measure.get("success_return") is not None:
            counts = [_successes(metrics, run, measure["success_return"]) for run in group.runs]
            success = number_text(measure["success_return"])
            row[f"episodes earning {success} before"] = _interval(
                [c for c in counts if c is not None]
            )
    row["final ||Q − Q*||∞"] = _interval(metrics.lasts(group, VALUE_ERROR), (0.0, None))
    returns = [float(np.mean([v for *_, v in metrics.rows(run, EPISODE_RETURN)] or [math.nan]))
               for run in group.runs]
    row["return while learning, undiscounted (per episode)"] = _interval(
        returns, info.return_bounds
    )
    return row


def optimal_values(metrics: Metrics, group: Group) -> list[float]:
    """Each run's V*(s0) at its learner's gamma: its last V^pi(s0) plus its last gap."""
    values, gaps = metrics.lasts(group, POLICY_VALUE), metrics.lasts(group, GAP)
    return [value + gap for value, gap in zip(values, gaps, strict=True)]


def gamma_of(group: Group) -> float:
    """The discount of the group's learner (NaN if it has none)."""
    return float(group.first["config"]["config"].get("gamma", math.nan))


def _successes(metrics: Metrics, run: dict[str, Any], threshold: float) -> int | None:
    """Episodes whose return reached ``threshold`` before the first epsilon-optimal point."""
    episodes = metrics.rows(run, EPISODE_RETURN)
    hit = _ever_below(metrics, run)
    if hit is None:
        return None
    return sum(1 for step, _, value in episodes if value >= threshold and (step or 0) <= hit[0])


def _bandit_row(metrics: Metrics, group: Group) -> dict[str, str]:
    horizon = int(group.first["config"]["budget"]["amount"])
    regrets = metrics.lasts(group, REGRET)
    bound = (group.first["result"] or {}).get("lai_robbins")
    row = {f"regret at T = {horizon:,}": _interval(regrets, (0.0, None))}
    if bound is not None:
        row["Lai-Robbins bound at T"] = number_text(float(bound))
        ratio = float(np.nanmean(regrets)) / bound if bound > 0 else math.nan
        row["regret / bound"] = number_text(ratio) if bound > 0 else "n/a"
    row["average reward per round"] = _interval(metrics.lasts(group, "bandit/average_reward"))
    return row


def summary_row(metrics: Metrics, group: Group, info: EnvInfo) -> dict[str, str]:
    """The cell's row of final figures, as the report's table of its kind shows them."""
    differ, every = _settings(group.first)
    row = {
        "grid": group.grid, "kind": group.kind, "env": group.env, "learner": group.label,
        "settings": differ, "all settings": every, "seeds": str(len(group.runs)),
    }
    if group.kind == "solver":
        row.update(_solver_row(metrics, group))
    elif group.kind == "bandit":
        row.update(_bandit_row(metrics, group))
    else:
        row.update(_learner_row(metrics, group, info))
    seconds = float(np.mean([run["wall_time"] or 0.0 for run in group.runs]))
    row["time per run"] = f"{seconds:.3g} s" if seconds >= 1 else f"{seconds * 1000:.3g} ms"
    return {key: value for key, value in row.items() if value != ""}


# -- the generated summaries -----------------------------------------------------------------
def exact_summary(where: str, groups: Sequence[Group], metrics: Metrics) -> str:
    """A sentence on the exact solutions of ``where``: the solvers agree, V*(s0)."""
    results = [g.first["result"] or {} for g in groups]
    value = number_text(metrics.last(groups[0].first, "solve/optimal_value"))
    gamma = number_text(float(results[0].get("gamma", math.nan)))
    names = words([g.label for g in groups])
    if len(groups) == 1:
        return f"{where}, {names} finds V*(s0) = {value} (discounted, γ = {gamma})."
    same = all(
        np.allclose(r["optimal_values"], results[0]["optimal_values"], atol=1e-6)
        and r["optimal_policy"] == results[0]["optimal_policy"]
        for r in results
    )
    if same:
        return (f"{where}, the solvers agree ({names}): V*(s0) = {value} (discounted, "
                f"γ = {gamma}), the same values within 1e-6 in every state and the same policy.")
    found = words([f"{g.label} {number_text(metrics.last(g.first, 'solve/optimal_value'))}"
                    for g in groups])
    return f"{where}, the solvers differ: V*(s0) = {found}."


def learner_summary(where: str, groups: Sequence[Group], metrics: Metrics) -> str:
    """Who became epsilon-optimal first and when; the final V^pi(s0); the successes before."""
    groups = [g for g in groups if g.kind == "mdp"]
    if not groups:
        return ""
    if not any(metrics.rows(g.first, GAP) for g in groups):  # no model: the returns only
        finals = [f"{g.label} {number_text(float(np.nanmean(metrics.lasts(g, GREEDY_RETURN))))}"
                  for g in groups if metrics.rows(g.first, GREEDY_RETURN)]
        return (f"{where}, the model is unknown, so returns alone judge the learners; the final "
                f"undiscounted greedy return: {words(finals)}." if finals else "")
    return " ".join(text for text in (
        _first_optimal(where, groups, metrics),
        _final_values(groups, metrics),
        _successes_before(groups, metrics),
    ) if text)


def _first_optimal(where: str, groups: Sequence[Group], metrics: Metrics) -> str:
    measure, unit = groups[0].measure, groups[0].unit or "steps"
    when = "episode" if unit == "episodes" else "step"
    ranked = []
    for group in groups:  # most seeds there first, then the earliest on average
        hits = [s for s in _reached(metrics, group) if math.isfinite(s)]
        ranked.append((-len(hits), float(np.mean(hits)) if hits else math.inf, group, len(hits)))
    ranked.sort(key=lambda item: item[:2])
    parts = []
    for _, mean, group, count in ranked:
        seeds = f"{count} of {len(group.runs)} seeds"
        parts.append(f"{group.label} never ({seeds} got there)" if count == 0 else
                     f"{group.label} at {when} {number_text(mean)} on average ({seeds})")
    epsilon, amount = measure["epsilon"], groups[0].first["config"]["budget"]["amount"]
    what = f"{epsilon:g}-optimal (an exact gap of at most {epsilon:g}) within {amount:,} {unit}"
    if len(groups) == 1:
        return f"{where}, the greedy policy became {what}: {parts[0]}."
    return f"{where}, the first to become {what}: {', then '.join(parts)}."


def _final_values(groups: Sequence[Group], metrics: Metrics) -> str:
    finals = [
        (g.label, number_text(float(np.nanmean(metrics.lasts(g, POLICY_VALUE))))) for g in groups
    ]
    optimal = number_text(float(np.nanmean(optimal_values(metrics, groups[0]))))
    if len(groups) == 1:
        return (f"At the end, the exact discounted value V^π(s0) of its greedy policy is "
                f"{finals[0][1]}, against V*(s0) = {optimal}.")
    return ("At the end, the exact discounted values V^π(s0) of the greedy policies are "
            f"{words([f'{label} {value}' for label, value in finals])}, against "
            f"V*(s0) = {optimal}.")


def _successes_before(groups: Sequence[Group], metrics: Metrics) -> str:
    measure = groups[0].measure
    if measure.get("success_return") is None:
        return ""
    counts = []
    for group in groups:
        found = [_successes(metrics, run, measure["success_return"]) for run in group.runs]
        hits = [count for count in found if count is not None]
        if hits:
            counts.append(f"{group.label} {number_text(float(np.mean(hits)))}")
    if not counts:
        return ""
    return (f"Episodes that earned at least {number_text(measure['success_return'])} before the "
            f"greedy policy became {measure['epsilon']:g}-optimal, on average over the seeds "
            f"that got there: {words(counts)}.")


def bandit_summary(where: str, groups: Sequence[Group], metrics: Metrics) -> str:
    """Sentences on the bandit agents of ``where``: their regret against the bound."""
    horizon = int(groups[0].first["config"]["budget"]["amount"])
    finals = sorted((float(np.mean(metrics.lasts(g, REGRET))), g.label) for g in groups)
    text = (f"{where}, the regret after T = {horizon:,} rounds, least first: "
            + words([f"{label} {number_text(value)}" for value, label in finals]) + ".")
    bound = (groups[0].first["result"] or {}).get("lai_robbins")
    if bound is not None:
        below = [label for value, label in finals if value < bound]
        text += f" The {BOUND_LABEL} at T is {number_text(float(bound))}"
        text += (f"; {words(below)} lie{'s' if len(below) == 1 else ''} below it, which a "
                 "finite horizon allows: the bound holds only as T grows without limit."
                 if below else "; every agent lies above it.")
    return text


# -- the figures ----------------------------------------------------------------------------
