"""The one table of learners an experiment or the command line can name.

Each row of :data:`LEARNERS` names a learner (``"q-learning"``), the kind of problem it
solves, where its class and its configuration dataclass live, and a one-line summary.
Nothing else is declared here: a learner's settings, their defaults, types, ranges and help
texts are its configuration dataclass's (:mod:`rlcore.configuration`), and the row builds
the learner as ``Class(env, config=config, seed=seed)`` (bandit agents:
``Class(num_arms, config=config, seed=seed)``). Classes and configurations are imported on
first use, so importing the registry imports no learner and never torch. Adding a learner
adds one row.

>>> spec = LEARNERS["q-learning"]
>>> spec.kind, spec.config_type(learning_rate=0.5).learning_rate
('mdp', 0.5)
>>> sorted(name for name, row in LEARNERS.items() if row.kind == "solver")
['policy-iteration', 'value-iteration']
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields
from typing import Any, Literal

from rlcore.validation import check_number

__all__ = [
    "LEARNERS",
    "LearnerSpec",
    "SolverConfig",
    "hyperparameter_names",
    "learner_spec",
]

Kind = Literal["mdp", "bandit", "solver"]


@dataclass(frozen=True)
class SolverConfig:
    """Settings of an exact solver run on the environment's model."""

    gamma: float | None = None
    """Discount; None keeps the model's own (0.99 for Gymnasium's toy-text envs)."""
    tol: float = 1e-8
    """Solver tolerance (value iteration)."""

    def __post_init__(self) -> None:
        if self.gamma is not None:
            check_number(self.gamma, "gamma", low=0.0, high=1.0)
        check_number(self.tol, "tol", low=0.0, low_open=True)


def _load(path: str) -> Any:
    """The object at ``"module:Name"``, imported on first use."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class LearnerSpec:
    """One registry row: what a learner solves, where it and its configuration live."""

    kind: Kind
    """``"mdp"`` (learner protocol), ``"bandit"`` (bandit protocol) or ``"solver"`` (exact)."""
    learner: str
    """``"module:Name"`` of the learner's class (a solver's function)."""
    config: str
    """``"module:Name"`` of its configuration dataclass (importable without torch)."""
    summary: str
    """One line for ``--list-learners`` and the command line's help."""
    extra: str | None = None
    """The optional dependencies it needs, as rlcore's extra (``"deep"``: torch), or None."""
    batched: bool = False
    """Whether the runner may run a cell's seeds as one batch, each seed's results identical
    to its run alone (:class:`rlcore.tabular.batched.BatchedRun` for the tabular learners,
    :class:`rlcore.deep.BatchedDQN` for DQN, :class:`rlcore.policy_search.BatchedReinforce`
    for REINFORCE)."""
    vector: bool = False
    """Whether it learns from a Gymnasium vector env (an env's ``num_envs`` in an experiment
    file, ``rlcore train --num-envs``): DQN and REINFORCE."""

    @property
    def config_type(self) -> type[Any]:
        """The configuration dataclass: the fields a file or the command line may set."""
        return _load(self.config)

    @property
    def learner_class(self) -> Any:
        """The learner's class (imports it, and torch for deep learners)."""
        return _load(self.learner)

    @property
    def class_name(self) -> str:
        """The learner's class name, as saved files name it."""
        return self.learner.partition(":")[2]

    def factory(self, env: Any, config: Any, seed: int) -> Any:
        """The learner built on ``env`` with ``config`` and ``seed`` (a solver: its function)."""
        if self.kind == "solver":
            return self.learner_class
        if self.kind == "bandit":
            return self.learner_class(len(env.means), config=config, seed=seed)
        return self.learner_class(env, config=config, seed=seed)


def _mdp(
    learner: str,
    config: str,
    summary: str,
    extra: str | None = None,
    *,
    batched: bool = False,
    vector: bool = False,
) -> LearnerSpec:
    return LearnerSpec("mdp", learner, config, summary, extra, batched, vector)


def _bandit(agent: str, summary: str) -> LearnerSpec:
    return LearnerSpec(
        "bandit", f"rlcore.bandits:{agent}", f"rlcore.bandits.config:{agent}Config", summary
    )


_SOLVER = "rlcore.experiments.registry:SolverConfig"
_TABULAR = "rlcore.tabular.config:TabularConfig"

#: name -> LearnerSpec: the one table experiment files and ``rlcore train`` are made from.
LEARNERS: dict[str, LearnerSpec] = {
    "value-iteration": LearnerSpec(
        "solver", "rlcore.mdp:value_iteration", _SOLVER, "exact: value iteration on env.mdp"
    ),
    "policy-iteration": LearnerSpec(
        "solver", "rlcore.mdp:policy_iteration", _SOLVER, "exact: policy iteration on env.mdp"
    ),
    "q-learning": _mdp(
        "rlcore.tabular:QLearning", _TABULAR, "Tabular Q-learning.", batched=True
    ),
    "sarsa": _mdp("rlcore.tabular:Sarsa", _TABULAR, "Tabular SARSA (on-policy).", batched=True),
    "expected-sarsa": _mdp(
        "rlcore.tabular:ExpectedSarsa", _TABULAR, "Tabular expected SARSA.", batched=True
    ),
    "model-based": _mdp(
        "rlcore.model_based:ModelBasedAgent",
        "rlcore.model_based.config:ModelBasedConfig",
        "Model-based: re-plan on the estimated MDP by value iteration (epsilon or R-max).",
    ),
    "dyna-q": _mdp(
        "rlcore.model_based:DynaQ",
        "rlcore.model_based.config:DynaQConfig",
        "Dyna-Q: Q-learning plus n model-replay updates per real step.",
    ),
    "prioritized-sweeping": _mdp(
        "rlcore.model_based:PrioritizedSweeping",
        "rlcore.model_based.config:PrioritizedSweepingConfig",
        "Prioritized sweeping: model backups ordered by their change.",
    ),
    "dqn": _mdp(
        "rlcore.deep:DQN",
        "rlcore.deep.config:DQNConfig",
        "Deep Q-learning (DQN): replay window and target network (needs torch).",
        "deep",
        batched=True,
        vector=True,
    ),
    "fitted-q": _mdp(
        "rlcore.deep:FittedQ",
        "rlcore.deep.config:FittedQConfig",
        "Fitted Q-learning: gather m points with Q_old, fit Q_new from scratch (needs torch).",
        "deep",
    ),
    "finite-difference": _mdp(
        "rlcore.policy_search:FiniteDifference",
        "rlcore.policy_search.config:FiniteDifferenceConfig",
        "Finite-difference policy gradient ascent (Key Equation 48).",
    ),
    "reinforce": _mdp(
        "rlcore.policy_search:Reinforce",
        "rlcore.policy_search.config:ReinforceConfig",
        "REINFORCE: likelihood-ratio policy gradient with reward-to-go and a baseline.",
        batched=True,
        vector=True,
    ),
    "epsilon-greedy": _bandit("EpsilonGreedy", "bandit: epsilon-greedy"),
    "explore-then-commit": _bandit("ExploreThenCommit", "bandit: explore then commit"),
    "ucb1": _bandit("UCB1", "bandit: UCB1"),
    "kl-ucb": _bandit("KLUCB", "bandit: KL-UCB"),
    "thompson": _bandit("ThompsonSampling", "bandit: Thompson sampling (Beta prior)"),
}


def learner_spec(name: str) -> LearnerSpec:
    """The registry row of ``name``, or a ValueError listing the known names."""
    try:
        return LEARNERS[name]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(name, list(LEARNERS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        known = ", ".join(sorted(LEARNERS))
        raise ValueError(f"unknown learner {name!r}{hint}; known learners: {known}") from None


def hyperparameter_names(name: str) -> tuple[str, ...]:
    """The fields of ``name``'s configuration dataclass."""
    return tuple(field.name for field in fields(learner_spec(name).config_type))
