"""Judging learners: exact metrics against the MDP's optimum, exact diagnostics, Monte Carlo."""

from rlcore.evaluation.diagnostics import ExactDiagnostics, model_of
from rlcore.evaluation.experiment import (
    Budget,
    EnvSpec,
    Experiment,
    ExperimentError,
    GridSpec,
    Measure,
    RunSpec,
    expand_runs,
)
from rlcore.evaluation.experiment_file import (
    builtin_suite,
    builtin_suite_text,
    load_experiment,
    parse_experiment,
)
from rlcore.evaluation.metrics import ExactReference, optimality_gap, value_error
from rlcore.evaluation.monte_carlo import EvaluationResult, evaluate
from rlcore.evaluation.registry import LEARNERS, LearnerSpec, learner_spec
from rlcore.evaluation.runner import BACKENDS, ExperimentResult, run_experiment
from rlcore.evaluation.store import ResultsStore, export_tensorboard

__all__ = [
    "BACKENDS",
    "LEARNERS",
    "Budget",
    "EnvSpec",
    "EvaluationResult",
    "ExactDiagnostics",
    "ExactReference",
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
    "evaluate",
    "expand_runs",
    "export_tensorboard",
    "learner_spec",
    "load_experiment",
    "model_of",
    "optimality_gap",
    "parse_experiment",
    "run_experiment",
    "value_error",
    "write_report",
]


def __getattr__(name: str) -> object:
    """Import the report (matplotlib) only when ``Report`` or ``write_report`` is used."""
    if name in ("Report", "write_report"):
        from rlcore.evaluation import report

        return getattr(report, name)
    raise AttributeError(f"module 'rlcore.evaluation' has no attribute {name!r}")
