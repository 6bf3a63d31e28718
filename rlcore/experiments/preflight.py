"""The whole experiment checked before anything runs: envs, learners, size, backend, folder.

Parsing (:mod:`rlcore.experiments.experiment_file`) checks a file's shape and each
hyperparameter's range. :func:`check_experiment` then does what a run would do first, once
per cell instead of once per seed: it makes every env of every grid with its kwargs
(through Gymnasium's registry only: :func:`rlcore.envs.make_registered`), builds every
learner on it with its config (so the learner's own checks refuse a tabular learner on a
``Box`` env), checks that exact solvers have a model to solve, and counts the runs
arithmetically (cells x seeds, nothing materialised) against :data:`MAX_RUNS`. It checks the
backend (Ray importable for ``"ray"``) and the output folder (creatable, writable) too, and
writes nothing itself. Every problem is one :class:`ExperimentError` line naming the file,
the grid, the key and the value.

>>> from rlcore.experiments.experiment_file import parse_experiment
>>> text = '''
... [[grid]]
... name = "lake"
... env = { id = "FrozenLake-v1", kwargs = { map_name = "9x9" } }
... budget = { steps = 100 }
... [[grid.learner]]
... name = "q-learning"
... '''
>>> try:
...     check_experiment(parse_experiment(text, source="lake.toml"))
... except ExperimentError as error:
...     print(error)  # doctest: +ELLIPSIS
lake.toml: grid[0] 'lake': env[0].kwargs: FrozenLake-v1 could not be made ...: KeyError: '9x9'
>>> check_experiment(parse_experiment(text.replace("9x9", "4x4"), source="lake.toml"))
3
>>> count_runs(parse_experiment(text.replace("9x9", "4x4"), source="lake.toml"))
3
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable, Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any

import gymnasium as gym

from rlcore.envs import check_env_kwargs, make_registered, make_registered_vector, registered_spec
from rlcore.experiments.registry import LEARNERS, LearnerSpec, learner_spec
from rlcore.experiments.runs import known_model, make_environment
from rlcore.experiments.spec import (
    BACKENDS,
    Budget,
    EnvSpec,
    Experiment,
    ExperimentError,
    GridSpec,
    LearnerEntry,
)

__all__ = [
    "MAX_RUNS",
    "cells",
    "check_backend",
    "check_experiment",
    "check_folder",
    "count_runs",
]

#: More runs than this are refused unless confirmed (``--allow-large``, ``max_runs=None``).
MAX_RUNS = 100_000

#: rlcore's extras and the module each installs.
_EXTRA_MODULES = {"deep": "torch", "ray": "ray"}

_BUDGET_UNITS = ("steps", "episodes", "rounds")


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _reason(error: BaseException) -> str:
    """A constructor's error as one line; its type is kept unless it is a ValueError."""
    text = _one_line(str(error))
    if isinstance(error, ValueError):
        return text
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _installed(extra: str) -> bool:
    return importlib.util.find_spec(_EXTRA_MODULES[extra]) is not None


# -- counting: cells x seeds, nothing materialised -----------------------------------------
def cells(experiment: Experiment) -> Iterator[tuple[GridSpec, EnvSpec, LearnerEntry]]:
    """Every (grid, env, learner) cell of the experiment, in run order; each has grid.seeds runs."""
    for grid in experiment.grids:
        for env in grid.envs:
            for entry in grid.learners:
                yield grid, env, entry


def count_runs(experiment: Experiment) -> int:
    """The number of runs, counted as cells x seeds (no run or seed is made)."""
    return sum(len(grid.envs) * len(grid.learners) * grid.seeds for grid in experiment.grids)


def _check_size(experiment: Experiment, max_runs: int | None) -> int:
    total = count_runs(experiment)
    if max_runs is None or total <= max_runs:
        return total
    index, grid = max(
        enumerate(experiment.grids),
        key=lambda item: len(item[1].envs) * len(item[1].learners) * item[1].seeds,
    )
    shape = " x ".join(
        _plural(count, noun)
        for count, noun in (
            (len(grid.envs), "env"),
            (len(grid.learners), "learner"),
            (grid.seeds, "seed"),
        )
    )
    raise ExperimentError(
        f"{experiment.source}: {total:,} runs is more than {max_runs:,} (the largest grid, "
        f"grid[{index}] {grid.name!r}: {shape}); confirm with --allow-large "
        "(library: max_runs=None)"
    )


def _plural(count: int, noun: str) -> str:
    return f"{count} {noun}" + ("" if count == 1 else "s")


# -- backend and output folder -------------------------------------------------------------
def check_backend(backend: str) -> None:
    """Refuse an unknown backend, or ``"ray"`` when Ray is not installed."""
    if backend not in BACKENDS:
        raise ExperimentError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if backend == "ray" and not _installed("ray"):
        raise ExperimentError(
            "backend 'ray' needs Ray, which is not installed: pip install 'rlcore[ray]'"
        )


def check_folder(folder: str | Path) -> Path:
    """``folder`` if it is a writable folder or could be made as one; else ExperimentError.

    Nothing is created: an existing path must be a folder; otherwise its nearest existing
    ancestor must be a folder this process may write into.
    """
    path = Path(folder)
    try:
        return _writable_folder(path)
    except OSError as error:  # a parent we may not even look into
        reason = error.strerror or str(error)
        raise ExperimentError(f"experiment folder {path}: cannot be checked: {reason}") from None


def _writable_folder(path: Path) -> Path:
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise ExperimentError(f"experiment folder {path}: exists and is not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ExperimentError(f"experiment folder {path}: is not writable")
        return path
    ancestor = path.absolute().parent
    while not (ancestor.exists() or ancestor.is_symlink()) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ExperimentError(
            f"experiment folder {path}: cannot be made: {ancestor} is not a folder"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ExperimentError(
            f"experiment folder {path}: cannot be made: {ancestor} is not writable"
        )
    return path


# -- one grid: its budget, its envs and its learners ---------------------------------------
class _Grid:
    """Raises ExperimentError prefixed with the file and the grid."""

    def __init__(self, experiment: Experiment, index: int, grid: GridSpec) -> None:
        self.grid = grid
        self.prefix = f"{experiment.source}: grid[{index}] {grid.name!r}"

    def fail(self, key: str, message: str) -> ExperimentError:
        return ExperimentError(f"{self.prefix}: {key}: {_one_line(message)}")

    def check_shape(self) -> dict[str, LearnerSpec]:
        """Seeds, labels, learner names and the budget (for experiments built in code)."""
        grid = self.grid
        if isinstance(grid.seeds, bool) or not isinstance(grid.seeds, int) or grid.seeds < 1:
            raise self.fail("seeds", f"must be an integer >= 1; got {grid.seeds!r}")
        for what, labels in (
            ("env", [e.label for e in grid.envs]),
            ("learner", [e.label for e in grid.learners]),
        ):
            if not labels:
                raise self.fail(what, f"the grid has no {what}")
            seen: set[str] = set()
            for label in labels:
                if label in seen:
                    raise self.fail(f"{what}.label", f"two {what}s share the label {label!r}")
                seen.add(label)
        specs = {}
        for entry in grid.learners:
            try:
                specs[entry.label] = learner_spec(entry.name)
            except ValueError as error:
                raise self.fail(f"learner {entry.label!r}", str(error)) from None
        needs_budget = any(spec.kind != "solver" for spec in specs.values())
        self.check_budget(grid.budget, needs_budget)
        return specs

    def check_budget(self, budget: Budget | None, needed: bool) -> None:
        if budget is None:
            if needed:
                raise self.fail("budget", "is required for learners (steps, episodes, rounds)")
            return
        amount = budget.amount
        if budget.unit not in _BUDGET_UNITS:
            raise self.fail("budget", f"unit must be one of {_BUDGET_UNITS}; got {budget.unit!r}")
        if isinstance(amount, bool) or not isinstance(amount, int) or amount < 1:
            raise self.fail(f"budget.{budget.unit}", f"must be an integer >= 1; got {amount!r}")
        bandits = {env.kind for env in self.grid.envs} == {"bandit"}
        if (budget.unit == "rounds") != bandits:
            raise self.fail(
                f"budget.{budget.unit}",
                f"bandits take rounds; MDP learners take steps or episodes; got {amount!r}",
            )

    def make_env(self, index: int, env: EnvSpec) -> Any:
        """The env of ``env`` made once, through the registry (ids) or the bandit's class."""
        key = f"env[{index}]"
        if env.bandit is not None:
            return self.attempt(key, f"{env.bandit} bandit", make_environment, env)
        env_id = str(env.id)
        self.attempt(f"{key}.id", env_id, registered_spec, env.id)
        for name, value in env.kwargs.items():  # one at a time, to name the key
            self.attempt(f"{key}.kwargs.{name}", env_id, check_env_kwargs, env_id, {name: value})
        where = f"{key}.kwargs" if env.kwargs else key
        made = self.attempt(where, env_id, make_registered, env_id, env.kwargs)
        if env.num_envs is None:
            return made
        made.close()
        return self.attempt(
            f"{key}.num_envs", env_id, make_registered_vector, env_id, env.num_envs, env.kwargs
        )

    def attempt(self, key: str, subject: str, function: Callable[..., Any], *args: Any) -> Any:
        """``function(*args)``; any error becomes one line naming ``key`` and ``subject``."""
        try:
            return function(*args)
        except Exception as error:  # an env's module or constructor may raise anything
            reason = _reason(error)
            raise self.fail(key, reason if subject in reason else f"{subject}: {reason}") from None

    def build(self, spec: LearnerSpec, entry: LearnerEntry, env: Any, label: str) -> None:
        """Build ``entry``'s learner on ``env`` once (solvers: check the env has a model)."""
        where = f"learner {entry.label!r}{_settings(entry)} on env {label!r}"
        if isinstance(env, gym.vector.VectorEnv) and not spec.vector:
            takers = ", ".join(name for name, row in LEARNERS.items() if row.vector)
            raise self.fail(
                where,
                f"{entry.name} learns from one env, not a vector env of num_envs="
                f"{env.num_envs} (learners that take num_envs: {takers})",
            )
        if spec.extra is not None and not _installed(spec.extra):
            module = _EXTRA_MODULES[spec.extra]
            raise self.fail(
                where,
                f"{entry.name} needs {module}, which is not installed: "
                f"pip install 'rlcore[{spec.extra}]'",
            )
        if spec.kind == "solver" and known_model(env) is None:
            raise self.fail(where, "the env has no known model to solve (rlcore or toy-text envs)")
        try:
            spec.factory(env, entry.config, 0)
        except Exception as error:  # any failure of the learner's own constructor
            raise self.fail(where, _reason(error)) from None


def _settings(entry: LearnerEntry) -> str:
    """`` with gamma=0.5, epsilon=1``: the fields set away from their defaults, not in the label."""
    config = entry.config
    try:
        default = type(config)()
        changed = [
            f"{item.name}={getattr(config, item.name)!r}"
            for item in fields(config)
            if getattr(config, item.name) != getattr(default, item.name)
            and f"{item.name}=" not in entry.label
        ]
    except (TypeError, ValueError):
        return ""
    return f" with {', '.join(changed)}" if changed else ""


def _build_grid(check: _Grid, specs: dict[str, LearnerSpec]) -> None:
    """Make each env of the grid once, build each of its learners on it, close it."""
    grid = check.grid
    for env_index, env in enumerate(grid.envs):
        made = check.make_env(env_index, env)
        try:
            for entry in grid.learners:
                check.build(specs[entry.label], entry, made, env.label)
        finally:
            close = getattr(made, "close", None)
            if callable(close):
                close()


def check_experiment(
    experiment: Experiment,
    *,
    backend: str = "process",
    folder: str | Path | None = None,
    max_runs: int | None = MAX_RUNS,
) -> int:
    """Check ``experiment`` whole before anything runs; return its number of runs.

    Checks the backend, the output ``folder`` (when given; nothing is created), the size
    (more than ``max_runs`` runs refused; None: no limit), then per grid its seeds, labels
    and budget, every env made once with its kwargs, and every learner built once on each
    of its envs. Raises :class:`ExperimentError`, one line naming the file, the grid, the
    key and the value. Builds no run and no seed list: memory does not grow with seeds.
    """
    check_backend(backend)
    if folder is not None:
        check_folder(folder)
    if not experiment.grids:
        raise ExperimentError(f"{experiment.source}: grid: the experiment has no grid")
    grids = [_Grid(experiment, index, grid) for index, grid in enumerate(experiment.grids)]
    specs = [check.check_shape() for check in grids]  # cheap checks first
    total = _check_size(experiment, max_runs)
    for check, grid_specs in zip(grids, specs, strict=True):
        _build_grid(check, grid_specs)
    return total
