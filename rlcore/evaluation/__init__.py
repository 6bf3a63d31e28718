"""Judging learners: exact metrics against the MDP's optimum, exact diagnostics, Monte Carlo."""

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
