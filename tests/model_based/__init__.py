"""Tests of rlcore.model_based."""
