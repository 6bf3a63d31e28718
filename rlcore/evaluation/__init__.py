"""Judging learners: exact metrics against the MDP's optimum (and, later, Monte Carlo)."""

from rlcore.evaluation.metrics import ExactReference, optimality_gap, value_error

__all__ = ["ExactReference", "optimality_gap", "value_error"]
