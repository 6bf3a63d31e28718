"""FiniteDifferenceConfig and ReinforceConfig: each learner's hyperparameters, declared once.

Everything else is derived from these classes (see :mod:`rlcore.configuration`): the
learners' constructor keywords (``Reinforce(env, learning_rate=0.05)`` is
``Reinforce(env, config=ReinforceConfig(learning_rate=0.05))``), the registry's rows, the
experiment files' keys, the ``rlcore train`` options and the configuration inside a saved
file. The policy's own sizes (its constructor's arguments) belong to the policy, not here.

>>> ReinforceConfig(baseline=True).baseline  # the constructor's older True/False forms
'running_mean'
>>> FiniteDifferenceConfig(perturbation=0.0)
Traceback (most recent call last):
...
ValueError: perturbation must be a number > 0; got 0.0

This module imports no torch.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Literal

from rlcore.validation import check_choice, check_integer, check_number, check_probability

__all__ = [
    "BASELINE_NAMES",
    "OPTIMIZER_NAMES",
    "POLICY_NAMES",
    "BaselineName",
    "FiniteDifferenceConfig",
    "OptimizerName",
    "PolicyName",
    "ReinforceConfig",
]

PolicyName = Literal["auto", "tabular_softmax", "linear_softmax", "linear_gaussian", "mlp_softmax"]
#: ``"auto"`` and the names of :data:`rlcore.policy_search.POLICIES`.
POLICY_NAMES: tuple[str, ...] = typing.get_args(PolicyName)
BaselineName = Literal["running_mean", "learned", "none"]
#: The baselines of :data:`rlcore.policy_search.baselines.BASELINES`, and ``"none"``.
BASELINE_NAMES: tuple[str, ...] = typing.get_args(BaselineName)
OptimizerName = Literal["adam", "sgd"]
#: The rows of :data:`rlcore.policy_search.optimizers.OPTIMIZERS`.
OPTIMIZER_NAMES: tuple[str, ...] = typing.get_args(OptimizerName)


def _positive(value: object, name: str) -> None:
    check_number(value, name, low=0.0, low_open=True)


def _flag(value: object, name: str) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False; got {value!r}")


@dataclass(frozen=True)
class FiniteDifferenceConfig:
    """Hyperparameters of :class:`~rlcore.policy_search.FiniteDifference` (Key Equation 48).

    The defaults are chosen so that the policy after the budget is as good as the best one
    the run passed through: with ``perturbation`` 0.5 and ``max_step`` 10 the step eta g is
    the gradient's own size on most steps, which shrinks as the returns around theta level
    off, and is exactly 0 once every perturbed return equals R(theta) (under common random
    numbers, when every episode of the estimate runs to the time limit), so a solved policy
    stays where it is. ``docs/policy_search.md`` has the measurements behind them.
    """

    policy: PolicyName = "auto"
    """P(a | s; theta) by name; auto: linear softmax, tabular softmax or linear Gaussian."""
    step_size: float = 0.1
    """eta of theta <- theta + eta g."""
    perturbation: float = 0.5
    """epsilon > 0, the offset of each parameter in Key Equation 48 (a smoothing scale)."""
    episodes_per_estimate: int = 2
    """m, the episodes averaged for each return R(theta + offset)."""
    central: bool = False
    """Central differences (2 P m episodes per gradient) instead of forward ((P + 1) m)."""
    gamma: float = 0.99
    """The discount of the return R."""
    max_step: float | None = 10.0
    """The largest norm of one step eta g, a trust region for outsized gradients (None: no cap)."""

    def __post_init__(self) -> None:
        check_choice(self.policy, "policy", POLICY_NAMES)
        _positive(self.step_size, "step_size")
        _positive(self.perturbation, "perturbation")
        check_integer(self.episodes_per_estimate, "episodes_per_estimate", minimum=1)
        _flag(self.central, "central")
        check_probability(self.gamma, "gamma")
        if self.max_step is not None:
            _positive(self.max_step, "max_step")


@dataclass(frozen=True)
class ReinforceConfig:
    """Hyperparameters of :class:`~rlcore.policy_search.Reinforce`."""

    policy: PolicyName = "auto"
    """P(a | s; theta) by name; auto: MLP softmax (torch), tabular softmax or linear Gaussian."""
    learning_rate: float = 0.01
    """alpha, the optimizer's step size."""
    gamma: float = 0.99
    """The discount of the reward-to-go G_t."""
    baseline: BaselineName = "running_mean"
    """b_t: running_mean (per time step), learned (a linear state value) or none."""
    episodes_per_update: int = 1
    """N, the episodes in each gradient."""
    normalize_returns: bool = True
    """Divide the advantages by the running standard deviation of the returns-to-go."""
    optimizer: OptimizerName = "adam"
    """adam, or sgd (plain gradient ascent)."""

    def __post_init__(self) -> None:
        check_choice(self.policy, "policy", POLICY_NAMES)
        if isinstance(self.baseline, bool) or self.baseline is None:
            # the constructor's older forms: True (running mean), False or None (none)
            object.__setattr__(self, "baseline", "running_mean" if self.baseline else "none")
        check_choice(self.baseline, "baseline", BASELINE_NAMES)
        _positive(self.learning_rate, "learning_rate")
        check_probability(self.gamma, "gamma")
        check_integer(self.episodes_per_update, "episodes_per_update", minimum=1)
        _flag(self.normalize_returns, "normalize_returns")
        check_choice(self.optimizer, "optimizer", OPTIMIZER_NAMES)
