"""Experiment files: a TOML grid of learners x environments x seeds, validated up front.

The format (read with :mod:`tomllib`; no code, no eval)::

    [experiment]
    name = "frozenlake"       # names the run folder
    seed = 0                  # root seed: every run's seed is spawned from it
    seeds = 5                 # seeds per cell

    [[grid]]
    name = "q-vs-model"
    description = "Q-learning against a model-based learner."   # the report prints it
    env = { id = "FrozenLake-v1", kwargs = { is_slippery = true } }
    budget = { steps = 20000 }                 # or episodes = N; bandits: rounds = N
    measure = { eval_every = 1000, eval_episodes = 20, exact = true, epsilon = 0.01 }

    [[grid.learner]]
    name = "q-learning"                        # a row of rlcore.experiments.registry.LEARNERS
    learning_rate = [0.1, 0.5]                 # a list sweeps: one cell per value

``env`` may be one table or an array of tables; a bandit problem is
``{ bandit = "bernoulli", means = [0.1, 0.5, 0.9] }`` (or ``"gaussian"`` with ``std``).
``{ id = "CartPole-v1", num_envs = 4 }`` trains the learners that learn from vector envs
(DQN, REINFORCE) on 4 sub-envs (:func:`rlcore.envs.make_registered_vector`; ``steps``
count the env steps of all of them) and evaluates them on one env.
Every error names the file, the key and the bad value. Parsing checks the file's shape, the
hyperparameters' types and ranges (each config dataclass's own checks) and that labels are
distinct; :func:`rlcore.experiments.preflight.check_experiment` then builds every env and
learner once, before anything runs.

>>> text = '''
... [experiment]
... name = "tiny"
... seeds = 2
... [[grid]]
... env = { id = "rlcore/Hallway-v0" }
... budget = { episodes = 5 }
... [[grid.learner]]
... name = "q-learning"
... learning_rate = [0.5, 1.0]
... '''
>>> from rlcore.experiments.spec import expand_runs
>>> experiment = parse_experiment(text, source="tiny.toml")
>>> runs = expand_runs(experiment)
>>> len(runs), runs[0].key
(4, 'grid0/rlcore-Hallway-v0/q-learning[learning_rate=0.5]/0')
"""

from __future__ import annotations

import itertools
import json
import re
import sys
from dataclasses import fields
from pathlib import Path
from typing import Any

from rlcore.configuration import FieldInfo, config_from_dict, describe
from rlcore.experiments.registry import LearnerSpec, learner_spec
from rlcore.experiments.spec import (
    BANDIT_KINDS,
    Budget,
    EnvSpec,
    Experiment,
    ExperimentError,
    GridSpec,
    LearnerEntry,
    Measure,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "builtin_suite",
    "builtin_suite_text",
    "experiment_descriptions",
    "load_experiment",
    "parse_experiment",
    "read_experiment_text",
]


# -- validation helpers ------------------------------------------------------------------
class _Checker:
    """Raises ExperimentError naming the file and the key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str, value: Any) -> ExperimentError:
        return ExperimentError(f"{self.source}: {key}: {problem}; got {value!r}")

    def refuse(self, key: str, message: str) -> ExperimentError:
        """An error whose message already quotes the value (a config's own check)."""
        return ExperimentError(f"{self.source}: {key}: {' '.join(message.split())}")

    def table(self, value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(key, "must be a table", value)
        return value

    def only(self, table: dict[str, Any], key: str, allowed: tuple[str, ...]) -> None:
        for name in table:
            if name not in allowed:
                problem = f"unknown key {name!r} (allowed: {', '.join(allowed)})"
                raise self.fail(f"{key}.{name}" if key else name, problem, table[name])

    def integer(self, value: Any, key: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.fail(key, f"must be an integer >= {minimum}", value)
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, "must be a number", value)
        return float(value)

    def text(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, "must be a non-empty string", value)
        return value

    def label(self, value: Any, key: str) -> str:
        label = self.text(value, key)
        if "/" in label:
            raise self.fail(key, "must not contain '/' (it separates a run key's parts)", label)
        return label

    def distinct(self, labels: list[tuple[str, str]], what: str) -> None:
        """Refuse the first (key, label) whose label an earlier one already has."""
        seen: set[str] = set()
        for key, label in labels:
            if label in seen:
                problem = f"two {what} of this grid share the label {label!r}; give each its own"
                raise self.fail(key, problem, label)
            seen.add(label)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=\[\],-]+", "-", text).strip("-")


def _env(check: _Checker, value: Any, key: str) -> EnvSpec:
    table = check.table(value, key)
    if ("id" in table) == ("bandit" in table):
        raise check.fail(key, "needs exactly one of 'id' (Gymnasium) or 'bandit'", table)
    if "id" in table:
        check.only(table, key, ("id", "kwargs", "num_envs", "label"))
        env_id = check.text(table["id"], f"{key}.id")
        make_kwargs = check.table(table.get("kwargs", {}), f"{key}.kwargs")
        num_envs = table.get("num_envs")
        default = _slug(env_id)
        if num_envs is not None:
            num_envs = check.integer(num_envs, f"{key}.num_envs", 1)
            default += f"[num_envs={num_envs}]"
        label = check.label(table.get("label", default), f"{key}.label")
        return EnvSpec(label, id=env_id, kwargs=dict(make_kwargs), num_envs=num_envs)
    check.only(table, key, ("bandit", "means", "std", "label"))
    family = table["bandit"]
    if family not in BANDIT_KINDS:
        raise check.fail(f"{key}.bandit", f"must be one of {BANDIT_KINDS}", family)
    means = table.get("means")
    if not isinstance(means, list) or len(means) < 2:
        raise check.fail(f"{key}.means", "must be a list of at least two numbers", means)
    means = [check.number(mean, f"{key}.means") for mean in means]
    if family == "bernoulli" and not all(0.0 <= mean <= 1.0 for mean in means):
        raise check.fail(f"{key}.means", "Bernoulli means must lie in [0, 1]", means)
    kwargs: dict[str, Any] = {"means": means}
    if "std" in table:
        if family != "gaussian":
            raise check.fail(f"{key}.std", "only a gaussian bandit has a std", table["std"])
        kwargs["std"] = check.number(table["std"], f"{key}.std")
    label = check.label(table.get("label", family), f"{key}.label")
    return EnvSpec(label, bandit=family, kwargs=kwargs)


def _budget(check: _Checker, value: Any, key: str) -> Budget:
    table = check.table(value, key)
    check.only(table, key, ("steps", "episodes", "rounds"))
    if len(table) != 1:
        raise check.fail(key, "needs exactly one of steps, episodes or rounds", table)
    ((unit, amount),) = table.items()
    return Budget(unit, check.integer(amount, f"{key}.{unit}", 1))


def _measure(check: _Checker, value: Any, key: str, budget: Budget | None) -> Measure:
    table = check.table(value, key)
    names = tuple(item.name for item in fields(Measure))
    check.only(table, key, names)
    default_every = max(1, budget.amount // 20) if budget is not None else 1
    every = check.integer(table.get("eval_every", default_every), f"{key}.eval_every", 1)
    episodes = check.integer(table.get("eval_episodes", 10), f"{key}.eval_episodes", 0)
    max_steps = check.integer(table.get("eval_max_steps", 1000), f"{key}.eval_max_steps", 1)
    exact = table.get("exact", True)
    if not isinstance(exact, bool):
        raise check.fail(f"{key}.exact", "must be true or false", exact)
    epsilon = check.number(table.get("epsilon", 0.01), f"{key}.epsilon")
    if epsilon < 0:
        raise check.fail(f"{key}.epsilon", "must be >= 0", epsilon)
    success = table.get("success_return")
    if success is not None:
        success = check.number(success, f"{key}.success_return")
    return Measure(every, episodes, max_steps, exact, epsilon, success)


def _accepts(info: FieldInfo, value: Any) -> bool:
    """Whether a TOML value can be setting ``info`` (its range is the config's to check)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    accepted = {
        "bool": isinstance(value, bool),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": number,
        "str": isinstance(value, str),
        "choice": isinstance(value, str),
        "ints": isinstance(value, list) and all(isinstance(item, int) for item in value),
        "schedule": number or isinstance(value, str),
    }
    return accepted[info.kind]


def _is_sweep(info: FieldInfo, value: Any) -> bool:
    """A list sweeps, except for a list-valued setting, which sweeps a list of lists."""
    if not isinstance(value, list):
        return False
    return info.kind != "ints" or (bool(value) and all(isinstance(item, list) for item in value))


_KIND_NAMES = {
    "bool": "true or false", "int": "an integer", "float": "a number", "str": "a string",
    "choice": "one of the choices", "ints": "a list of integers",
    "schedule": "a number or a schedule such as \"linear:1,0.05,10000\"",
}


def _format_value(value: Any) -> str:
    return json.dumps(value) if isinstance(value, list) else f"{value}"


def _learners(
    check: _Checker, value: Any, key: str, env_kinds: set[str], budget: Budget | None
) -> list[LearnerEntry]:
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list) or not value:
        raise check.fail(key, "must be one or more [[grid.learner]] tables", value)
    entries: list[LearnerEntry] = []
    labels: list[tuple[str, str]] = []
    for index, item in enumerate(value):
        made = _learner(check, item, f"{key}[{index}]", env_kinds, budget)
        entries.extend(made)
        labels.extend((f"{key}[{index}].label", entry.label) for entry in made)
    check.distinct(labels, "learners")
    return entries


def _learner(
    check: _Checker, value: Any, key: str, env_kinds: set[str], budget: Budget | None
) -> list[LearnerEntry]:
    table = dict(check.table(value, key))
    name = check.text(table.pop("name", None), f"{key}.name")
    try:
        spec: LearnerSpec = learner_spec(name)
    except ValueError as error:
        problem = str(error).replace(f"unknown learner {name!r}", "unknown learner")
        raise check.fail(f"{key}.name", problem, name) from None
    wanted = "bandit" if spec.kind == "bandit" else "mdp"
    if env_kinds != {wanted}:
        raise check.fail(f"{key}.name", f"{name!r} needs {wanted} environments only", name)
    label = check.label(table.pop("label", name), f"{key}.label")
    axes = _axes(check, spec, table, key)
    swept = [axis[0][0] for axis in axes if len(axis) > 1]
    entries = []
    for combination in itertools.product(*axes):
        options = dict(combination)
        if "horizon" in _settings(spec) and "horizon" not in options and budget is not None:
            if budget.unit == "steps":  # the schedules' horizon: the run's whole budget
                options["horizon"] = budget.amount
        try:
            config = config_from_dict(spec.config_type, options, owner=name)
        except (TypeError, ValueError) as error:
            problem = f"rejected by {spec.config_type.__name__}: {error}"
            raise check.fail(key, problem, options) from None
        suffix = ",".join(f"{p}={_format_value(options[p])}" for p in swept)
        entries.append(LearnerEntry(name, f"{label}[{suffix}]" if suffix else label, config))
    return entries


def _settings(spec: LearnerSpec) -> dict[str, FieldInfo]:
    return {info.name: info for info in describe(spec.config_type)}


def _axes(
    check: _Checker, spec: LearnerSpec, table: dict[str, Any], key: str
) -> list[list[tuple[str, Any]]]:
    """One list of (field, value) per setting, each value checked on its own."""
    settings = _settings(spec)
    check.only(table, key, tuple(settings))
    axes: list[list[tuple[str, Any]]] = []
    for param, raw in table.items():
        info = settings[param]
        options = raw if _is_sweep(info, raw) else [raw]
        if not options:
            raise check.fail(f"{key}.{param}", "a sweep needs at least one value", raw)
        for option in options:
            if not _accepts(info, option):
                raise check.fail(f"{key}.{param}", f"must be {_KIND_NAMES[info.kind]}", option)
            try:  # the config's own range check, with this field's key in the message
                config_from_dict(spec.config_type, {param: option})
            except (TypeError, ValueError) as error:
                raise check.refuse(f"{key}.{param}", str(error)) from None
        axes.append([(param, option) for option in options])
    return axes


def _grid(check: _Checker, value: Any, key: str, seeds: int) -> GridSpec:
    table = check.table(value, key)
    allowed = ("name", "description", "env", "learner", "budget", "measure", "seeds")
    check.only(table, key, allowed)
    name = _slug(
        check.text(table.get("name", key.replace("[", "").replace("]", "")), f"{key}.name")
    )
    description = _description(check, table.get("description", ""), f"{key}.description")
    raw_envs = table.get("env")
    if isinstance(raw_envs, dict):
        raw_envs = [raw_envs]
    if not isinstance(raw_envs, list) or not raw_envs:
        raise check.fail(f"{key}.env", "must be a table or a non-empty array of tables", raw_envs)
    envs = tuple(_env(check, item, f"{key}.env[{i}]") for i, item in enumerate(raw_envs))
    check.distinct([(f"{key}.env[{i}].label", env.label) for i, env in enumerate(envs)], "envs")
    kinds = {env.kind for env in envs}
    budget = _budget(check, table["budget"], f"{key}.budget") if "budget" in table else None
    learners = _learners(check, table.get("learner"), f"{key}.learner", kinds, budget)
    needs_budget = any(learner_spec(entry.name).kind != "solver" for entry in learners)
    if needs_budget and budget is None:
        raise check.fail(
            f"{key}.budget", "is required for learners (steps, episodes, rounds)", None
        )
    if budget is not None and (budget.unit == "rounds") != (kinds == {"bandit"}):
        problem = "bandits take rounds; MDP learners take steps or episodes"
        raise check.fail(f"{key}.budget.{budget.unit}", problem, budget.amount)
    measure = _measure(check, table.get("measure", {}), f"{key}.measure", budget)
    grid_seeds = check.integer(table.get("seeds", seeds), f"{key}.seeds", 1)
    return GridSpec(name, envs, tuple(learners), budget, measure, grid_seeds, description)


def _description(check: _Checker, value: Any, key: str) -> str:
    """A description: a string, its lines joined (a multi-line TOML string reads as prose)."""
    if not isinstance(value, str):
        raise check.fail(key, "must be a string", value)
    return _prose(value)


def _prose(value: Any) -> str:
    return " ".join(value.split()) if isinstance(value, str) else ""


def parse_experiment(text: str, *, source: str = "<string>") -> Experiment:
    """Parse and validate an experiment from TOML text; ``source`` names it in errors."""
    check = _Checker(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ExperimentError(f"{source}: not valid TOML: {error}") from None
    check.only(data, "", ("experiment", "grid"))
    header = check.table(data.get("experiment", {}), "experiment")
    check.only(header, "experiment", ("name", "seed", "seeds", "description"))
    name = _slug(
        check.text(header.get("name", Path(source).stem or "experiment"), "experiment.name")
    )
    seed = check.integer(header.get("seed", 0), "experiment.seed", 0)
    seeds = check.integer(header.get("seeds", 3), "experiment.seeds", 1)
    description = _description(check, header.get("description", ""), "experiment.description")
    raw_grids = data.get("grid")
    if not isinstance(raw_grids, list) or not raw_grids:
        raise check.fail("grid", "needs at least one [[grid]] table", raw_grids)
    grids = tuple(_grid(check, item, f"grid[{i}]", seeds) for i, item in enumerate(raw_grids))
    names = [grid.name for grid in grids]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise check.fail("grid.name", "grid names must be unique", duplicated[0])
    return Experiment(name, seed, grids, source, description)


def experiment_descriptions(text: str) -> tuple[str, dict[str, str]]:
    """The experiment's description and each grid's, by grid name, from an experiment file.

    Read leniently, for the report of runs already made (the file was checked when they
    ran): text that is not TOML gives ``("", {})``, a missing description ``""``.

    >>> experiment_descriptions('''
    ... [experiment]
    ... description = "Two grids."
    ... [[grid]]
    ... name = "exact"
    ... description = "The exact   answers."
    ... [[grid]]
    ... ''')
    ('Two grids.', {'exact': 'The exact answers.', 'grid1': ''})
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return "", {}
    header = data.get("experiment")
    about = header.get("description", "") if isinstance(header, dict) else ""
    grids: dict[str, str] = {}
    raw_grids = data.get("grid")
    for index, table in enumerate(raw_grids if isinstance(raw_grids, list) else []):
        name = table.get("name", f"grid{index}") if isinstance(table, dict) else None
        if isinstance(name, str):
            grids[_slug(name)] = _prose(table.get("description", ""))
    return _prose(about), grids


def read_experiment_text(path: str | Path) -> str:
    """The text of an experiment file; an ExperimentError naming it if unreadable or not UTF-8."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        reason = error.strerror or str(error)
        raise ExperimentError(f"{path}: cannot read the experiment file: {reason}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ExperimentError(
            f"{path}: is not UTF-8 text (byte {data[error.start]:#04x} at offset {error.start}); "
            "save the experiment file as UTF-8"
        ) from None


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (its shape; see also ``check_experiment``)."""
    return parse_experiment(read_experiment_text(path), source=str(path))


def builtin_suite_text() -> str:
    """The TOML text of the built-in suite, ``rlcore/experiments/builtin.toml``."""
    from importlib import resources

    return (
        resources.files("rlcore").joinpath("experiments/builtin.toml").read_text(encoding="utf-8")
    )


def builtin_suite() -> Experiment:
    """The built-in suite that ``rlcore experiment`` runs when given no file."""
    return parse_experiment(builtin_suite_text(), source="rlcore/experiments/builtin.toml")
