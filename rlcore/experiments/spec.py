"""The experiment's data: environments, budgets, measurements, grids and runs.

An experiment file (:mod:`rlcore.experiments.experiment_file`) becomes an
:class:`Experiment` of :class:`GridSpec` s; :func:`expand_runs` turns it into
:class:`RunSpec` s, one per grid cell and seed, each JSON-able for the store and workers.
:func:`run_identity` is a run's whole resolved configuration, what the store compares when
an experiment is resumed.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from rlcore import __version__
from rlcore.configuration import config_from_dict, config_to_dict
from rlcore.experiments.registry import learner_spec
from rlcore.seeding import spawn_seeds

__all__ = [
    "BACKENDS",
    "BANDIT_KINDS",
    "Budget",
    "EnvSpec",
    "Experiment",
    "ExperimentError",
    "GridSpec",
    "LearnerEntry",
    "Measure",
    "RunSpec",
    "expand_runs",
    "identity_changes",
    "identity_json",
    "run_identity",
]

BANDIT_KINDS = ("bernoulli", "gaussian")
#: Where runs execute: this process, local worker processes, or Ray (see the runner).
BACKENDS = ("serial", "process", "ray")


class ExperimentError(ValueError):
    """An invalid experiment file; the message names the file, the key and the value."""


@dataclass(frozen=True)
class EnvSpec:
    """One environment of a grid: a Gymnasium id with kwargs, or a bandit problem."""

    label: str
    """Short name used in run keys and figure names."""
    id: str | None = None
    """Gymnasium id (rlcore's ids are registered), or None for a bandit."""
    bandit: str | None = None
    """Bandit family (``"bernoulli"`` or ``"gaussian"``), or None for an MDP env."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make`` or of the bandit's constructor."""
    num_envs: int | None = None
    """Learners train on a vector env of this many sub-envs
    (:func:`rlcore.envs.make_registered_vector`; DQN and REINFORCE), evaluations on one env;
    None: one env for both."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON data; ``num_envs`` only where set.

        One-env runs keep the identities they were stored with.
        """
        data = asdict(self)
        if data["num_envs"] is None:
            del data["num_envs"]
        return data

    @property
    def kind(self) -> str:
        """``"bandit"`` or ``"mdp"``."""
        return "bandit" if self.bandit is not None else "mdp"


@dataclass(frozen=True)
class Budget:
    """How long each run learns: steps or episodes (MDPs), rounds (bandits)."""

    unit: str
    """``"steps"``, ``"episodes"`` or ``"rounds"``."""
    amount: int
    """How many."""


@dataclass(frozen=True)
class Measure:
    """What to record while learning."""

    eval_every: int
    """Measure every this many budget units (steps, episodes or rounds)."""
    eval_episodes: int = 10
    """Greedy Monte Carlo episodes per measurement (0: none)."""
    eval_max_steps: int = 1000
    """Cap on the length of one evaluation episode."""
    exact: bool = True
    """Exact gap and ||Q - Q*|| where the model is known."""
    epsilon: float = 0.01
    """A policy is epsilon-optimal when its exact gap is at most this."""
    success_return: float | None = None
    """An episode whose return reaches this is a success (e.g. a trip to the hallway's end)."""


@dataclass(frozen=True)
class LearnerEntry:
    """One learner of a grid after expanding its sweeps: a registry name and a config."""

    name: str
    """Registry name."""
    label: str
    """Name with the swept values, e.g. ``q-learning[learning_rate=0.5]``."""
    config: Any
    """The frozen config dataclass."""


@dataclass(frozen=True)
class GridSpec:
    """One ``[[grid]]`` table: environments x learners, with a budget and measurements."""

    name: str
    envs: tuple[EnvSpec, ...]
    learners: tuple[LearnerEntry, ...]
    budget: Budget | None
    measure: Measure
    seeds: int
    description: str = ""
    """What the grid shows, from its ``description`` key (the report prints it)."""


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file."""

    name: str
    seed: int
    grids: tuple[GridSpec, ...]
    source: str
    description: str = ""


@dataclass(frozen=True)
class RunSpec:
    """One run: a cell of a grid and one seed. Everything a worker needs, JSON-able."""

    key: str
    grid: str
    env: EnvSpec
    learner: str
    label: str
    config: Any
    seed_index: int
    seed: int
    budget: Budget | None
    measure: Measure

    def to_json(self) -> str:
        """The run as JSON (stored in the runs table, read back by workers)."""
        data = {
            "key": self.key,
            "grid": self.grid,
            "env": self.env.to_dict(),
            "learner": self.learner,
            "label": self.label,
            "config": config_to_dict(self.config),
            "seed_index": self.seed_index,
            "seed": self.seed,
            "budget": None if self.budget is None else asdict(self.budget),
            "measure": asdict(self.measure),
        }
        return json.dumps(data, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> RunSpec:
        """Rebuild a run from :meth:`to_json`."""
        data = json.loads(text)
        config = config_from_dict(learner_spec(data["learner"]).config_type, data["config"])
        budget = None if data["budget"] is None else Budget(**data["budget"])
        return cls(
            data["key"],
            data["grid"],
            EnvSpec(**data["env"]),
            data["learner"],
            data["label"],
            config,
            data["seed_index"],
            data["seed"],
            budget,
            Measure(**data["measure"]),
        )


def expand_runs(experiment: Experiment) -> list[RunSpec]:
    """Every run of the experiment: grid x env x learner cell x seed, in file order.

    The i-th seed of every cell is ``spawn_seeds(experiment.seed, n)[i]``: it depends on the
    root seed and i only, never on the order or the place the runs execute.
    """
    runs = []
    for grid in experiment.grids:
        seeds = spawn_seeds(experiment.seed, grid.seeds)
        for env, entry in itertools.product(grid.envs, grid.learners):
            for index, seed in enumerate(seeds):
                key = f"{grid.name}/{env.label}/{entry.label}/{index}"
                runs.append(
                    RunSpec(
                        key,
                        grid.name,
                        env,
                        entry.name,
                        entry.label,
                        entry.config,
                        index,
                        seed,
                        grid.budget,
                        grid.measure,
                    )
                )
    keys = [run.key for run in runs]
    if len(set(keys)) != len(keys):
        duplicate = next(key for key in keys if keys.count(key) > 1)
        raise ExperimentError(
            f"{experiment.source}: two runs share the key {duplicate!r}; "
            "give the learners or envs distinct labels"
        )
    return runs


def run_identity(run: RunSpec, root_seed: int) -> dict[str, Any]:
    """A run's whole resolved configuration: two runs with equal identities are the same run.

    The learner and every hyperparameter after defaults, the environment (Gymnasium id or
    bandit family, and kwargs), the budget, the measurements, the root seed, the seed index
    and seed, and the rlcore version. Keys and labels only name a run; they are left out.
    """
    env = run.env.to_dict()
    del env["label"]
    return {
        "learner": run.learner,
        "config": config_to_dict(run.config),
        "env": env,
        "budget": None if run.budget is None else asdict(run.budget),
        "measure": asdict(run.measure),
        "root_seed": root_seed,
        "seed_index": run.seed_index,
        "seed": run.seed,
        "rlcore": __version__,
    }


def identity_json(identity: Mapping[str, Any]) -> str:
    """The canonical JSON of an identity (sorted keys, no spaces): equal identities, equal text."""
    return json.dumps(identity, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def identity_changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """What differs between two identities, e.g. ``["epsilon 0.2 -> 0.9", "root seed 0 -> 1"]``.

    >>> identity_changes({"config": {"epsilon": 0.2}, "budget": {"unit": "steps", "amount": 300}},
    ...                  {"config": {"epsilon": 0.9}, "budget": {"unit": "steps", "amount": 400}})
    ['epsilon 0.2 -> 0.9', 'budget steps 300 -> 400']
    """
    before, after = _flat_identity(old), _flat_identity(new)
    changes = []
    for name in [*after, *(name for name in before if name not in after)]:
        was, now = before.get(name), after.get(name)
        if json.dumps(was) == json.dumps(now):  # 1, 1.0 and true differ
            continue
        if name == "seed" and _seeds_moved(before, after):
            continue  # spawned from the root seed and the seed index: no news
        if name == "budget" and was and now and was[0] == now[0]:
            changes.append(f"budget {was[0]} {was[1]} -> {now[1]}")
        else:
            changes.append(f"{name} {_show(name, was)} -> {_show(name, now)}")
    return changes


def _flat_identity(identity: Mapping[str, Any]) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for section, prefix in (("config", ""), ("env", "env "), ("measure", "measure ")):
        for name, value in (identity.get(section) or {}).items():
            if name == "kwargs" and isinstance(value, dict):
                flat.update({f"{prefix}{key}": item for key, item in value.items()})
            else:
                flat[prefix + name] = value
    if "learner" in identity:
        flat["learner"] = identity["learner"]
    if identity.get("budget"):
        flat["budget"] = (identity["budget"]["unit"], identity["budget"]["amount"])
    for name in ("root_seed", "seed_index", "seed", "rlcore"):
        if name in identity:
            flat[name.replace("_", " ")] = identity[name]
    return flat


def _seeds_moved(before: Mapping[str, Any], after: Mapping[str, Any]) -> bool:
    """Whether the root seed or the seed index differ (the seed then differs too)."""
    return any(
        json.dumps(before.get(name)) != json.dumps(after.get(name))
        for name in ("root seed", "seed index")
    )


def _show(name: str, value: Any) -> str:
    if value is None:
        return "none"
    if name == "budget":
        return f"{value[0]} {value[1]}"
    return json.dumps(value)
