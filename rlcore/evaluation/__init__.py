"""Judging one learner: exact metrics against the MDP's optimum, exact diagnostics, Monte Carlo.

This package imports no store, runner or report. The names it exported for experiments
before they moved to :mod:`rlcore.experiments` (``run_experiment``, ``ResultsStore``,
``LEARNERS``, ...) still resolve here, imported from there on first use, so that
``import rlcore.evaluation`` stays light.

>>> from rlcore.envs import hallway_mdp
>>> optimality_gap(hallway_mdp(gamma=0.9), [1, 1, 1, 1, 0])
0.0
"""

from __future__ import annotations

import importlib
from typing import Any

from rlcore.evaluation.diagnostics import ExactDiagnostics, model_of
from rlcore.evaluation.metrics import ExactReference, optimality_gap, value_error
from rlcore.evaluation.monte_carlo import EvaluationResult, evaluate

__all__ = [
    "EvaluationResult",
    "ExactDiagnostics",
    "ExactReference",
    "evaluate",
    "model_of",
    "optimality_gap",
    "value_error",
]

#: Names that moved to :mod:`rlcore.experiments` and still resolve here.
MOVED = (
    "BACKENDS",
    "LEARNERS",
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
    "builtin_suite",
    "builtin_suite_text",
    "expand_runs",
    "export_tensorboard",
    "learner_spec",
    "load_experiment",
    "parse_experiment",
    "run_experiment",
    "write_report",
)


def __getattr__(name: str) -> Any:
    if name in MOVED:
        return getattr(importlib.import_module("rlcore.experiments"), name)
    raise AttributeError(f"module 'rlcore.evaluation' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *MOVED])
