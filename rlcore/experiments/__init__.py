"""Experiments: TOML grids of learners x environments x seeds, run, stored and reported.

- :mod:`~rlcore.experiments.spec`: the experiment's data (grids, envs, budgets, runs);
- :mod:`~rlcore.experiments.experiment_file`: experiment files (TOML) and the built-in suite;
- :mod:`~rlcore.experiments.registry`: the one table of learners an experiment can name;
- :mod:`~rlcore.experiments.preflight`: the whole experiment checked before anything runs;
- :mod:`~rlcore.experiments.runner` and :mod:`~rlcore.experiments.runs`: the backends
  (serial, processes, Ray) and one run;
- :mod:`~rlcore.experiments.store` and :mod:`~rlcore.experiments.export`: the SQLite
  results store and its CSV / TensorBoard export;
- :mod:`~rlcore.experiments.report` and :mod:`~rlcore.experiments.figures`: report.html and
  its figures (matplotlib, imported only when a report is written);
- the comparison tables of the docs (:mod:`~rlcore.experiments.model_based_comparison`,
  :mod:`~rlcore.experiments.policy_search_comparison`).

Learners are consumed only through their protocols and the registry; this package is the
only one (with the command line) that knows every learner.
"""

from __future__ import annotations

from typing import Any

from rlcore.experiments.experiment_file import (
    builtin_suite,
    builtin_suite_text,
    load_experiment,
    parse_experiment,
)
from rlcore.experiments.preflight import MAX_RUNS, check_experiment
from rlcore.experiments.registry import LEARNERS, LearnerSpec, learner_spec
from rlcore.experiments.runner import BACKENDS, ExperimentResult, run_experiment
from rlcore.experiments.spec import (
    Budget,
    EnvSpec,
    Experiment,
    ExperimentError,
    GridSpec,
    Measure,
    RunSpec,
    expand_runs,
)
from rlcore.experiments.store import ResultsStore, StoreError, export_tensorboard

__all__ = [
    "BACKENDS",
    "LEARNERS",
    "MAX_RUNS",
    "Budget",
    "EnvSpec",
    "Experiment",
    "ExperimentError",
    "ExperimentResult",
    "GridSpec",
    "LearnerSpec",
    "Measure",
    "Report",
    "ResultsStore",
    "RunSpec",
    "StoreError",
    "builtin_suite",
    "builtin_suite_text",
    "check_experiment",
    "expand_runs",
    "export_tensorboard",
    "learner_spec",
    "load_experiment",
    "parse_experiment",
    "run_experiment",
    "write_report",
]


def __getattr__(name: str) -> Any:
    """Import the report (matplotlib) only when ``Report`` or ``write_report`` is used."""
    if name in ("Report", "write_report"):
        from rlcore.experiments import report

        return getattr(report, name)
    raise AttributeError(f"module 'rlcore.experiments' has no attribute {name!r}")
