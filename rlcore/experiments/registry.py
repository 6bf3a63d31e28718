"""The one table of learners an experiment can name: config dataclass and factory per row.

Each row of :data:`LEARNERS` maps a name used in experiment files (``"q-learning"``) to a
:class:`LearnerSpec`: the kind of problem it solves, a frozen config dataclass whose fields
are the hyperparameters a file may set (with their defaults), and a factory that builds the
learner from an environment, a config and a seed. Factories import their learner lazily, so
importing the registry never imports torch. Adding a learner adds one row.

>>> spec = LEARNERS["q-learning"]
>>> spec.kind, spec.config_type(learning_rate=0.5).learning_rate
('mdp', 0.5)
>>> sorted(name for name, row in LEARNERS.items() if row.kind == "solver")
['policy-iteration', 'value-iteration']
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

__all__ = [
    "LEARNERS",
    "BanditAgentConfig",
    "EpsilonGreedyBanditConfig",
    "ExploreThenCommitConfig",
    "FiniteDifferenceConfig",
    "KLUCBConfig",
    "LearnerSpec",
    "ModelBasedConfig",
    "PlanningConfig",
    "ReinforceConfig",
    "SolverConfig",
    "SweepingConfig",
    "TabularConfig",
    "ThompsonConfig",
    "config_dict",
    "hyperparameter_names",
    "learner_spec",
]

Kind = Literal["mdp", "bandit", "solver"]


# -- range checks of the config fields (run when a config is built: when a file is read) --
def _number(name: str, value: Any, low: float, high: float, *, open_high: bool = False) -> None:
    """Refuse ``value`` unless it is a finite number in [low, high] (or [low, high))."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
    if value < low or value > high or (open_high and value >= high):
        bracket = ")" if open_high else "]"
        raise ValueError(f"{name} must be in [{low:g}, {high:g}{bracket}; got {value!r}")


def _positive(name: str, value: Any) -> None:
    """Refuse ``value`` unless it is a finite number > 0."""
    _number(name, value, 0.0, math.inf)
    if value <= 0:
        raise ValueError(f"{name} must be > 0; got {value!r}")


def _count(name: str, value: Any, minimum: int) -> None:
    """Refuse ``value`` unless it is an integer >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")


def _choice(name: str, value: Any, allowed: tuple[Any, ...]) -> None:
    """Refuse ``value`` unless it is one of ``allowed`` (booleans compared as booleans)."""
    if not any(
        value is option or (type(value) is type(option) and value == option) for option in allowed
    ):
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")


def _learning_rate(value: Any) -> None:
    """A number in [0, 1], or a schedule string whose values stay in [0, 1]."""
    if isinstance(value, str):
        try:
            smallest, largest = _schedule(value).bounds()
        except ValueError as error:
            raise ValueError(f"learning_rate {value!r} is not a valid schedule: {error}") from None
        if smallest < 0.0 or largest > 1.0:
            raise ValueError(f"learning_rate must stay in [0, 1]; got {value!r}")
    else:
        _number("learning_rate", value, 0.0, 1.0)


@dataclass(frozen=True)
class TabularConfig:
    """Hyperparameters of the tabular TD learners (defaults from API.md)."""

    learning_rate: float | str = 0.1
    """alpha in [0, 1]; a schedule string such as ``"visit_count:0.8"`` is also accepted."""
    gamma: float = 0.99
    """The learner's discount."""
    epsilon: float = 0.1
    """Epsilon-greedy's exploration rate."""
    q_init: float = 0.0
    """Initial Q-value of every pair (large values are optimistic)."""

    def __post_init__(self) -> None:
        _learning_rate(self.learning_rate)  # a bad schedule string fails when the file is read
        _number("gamma", self.gamma, 0.0, 1.0)
        _number("epsilon", self.epsilon, 0.0, 1.0)
        _number("q_init", self.q_init, -math.inf, math.inf)


@dataclass(frozen=True)
class ModelBasedConfig:
    """Hyperparameters of the certainty-equivalence agent (defaults from rlcore.model_based)."""

    gamma: float = 0.99
    """Discount of the estimated MDP, below 1."""
    exploration: str = "epsilon_greedy"
    """``"epsilon_greedy"`` or ``"rmax"``."""
    epsilon: float = 0.1
    """Exploration rate under epsilon-greedy."""
    smoothing: float = 1.0
    """Laplace pseudo-count."""
    known_threshold: int = 5
    """R-max's m."""
    planning_interval: int = 1
    """Re-plan every k steps."""

    def __post_init__(self) -> None:
        _number("gamma", self.gamma, 0.0, 1.0, open_high=True)
        _choice("exploration", self.exploration, ("epsilon_greedy", "rmax"))
        _number("epsilon", self.epsilon, 0.0, 1.0)
        _number("smoothing", self.smoothing, 0.0, math.inf)
        _count("known_threshold", self.known_threshold, 1)
        _count("planning_interval", self.planning_interval, 1)


@dataclass(frozen=True)
class PlanningConfig:
    """Hyperparameters of Dyna-Q (Sutton 1990): Q-learning plus planning from the model."""

    learning_rate: float = 0.1
    """alpha of the real and the simulated updates."""
    gamma: float = 0.99
    """The learner's discount."""
    epsilon: float = 0.1
    """Epsilon-greedy's exploration rate."""
    q_init: float = 0.0
    """Initial Q-value of every pair."""
    planning_steps: int = 10
    """Simulated updates per real step (Sutton and Barto's n)."""

    def __post_init__(self) -> None:
        _number("learning_rate", self.learning_rate, 0.0, 1.0)
        _number("gamma", self.gamma, 0.0, 1.0)
        _number("epsilon", self.epsilon, 0.0, 1.0)
        _number("q_init", self.q_init, -math.inf, math.inf)
        _count("planning_steps", self.planning_steps, 0)


@dataclass(frozen=True)
class SweepingConfig:
    """Hyperparameters of prioritized sweeping (Moore and Atkeson 1993)."""

    gamma: float = 0.99
    """The learner's discount."""
    epsilon: float = 0.1
    """Epsilon-greedy's exploration rate."""
    q_init: float = 0.0
    """Initial Q-value of every pair."""
    planning_steps: int = 10
    """Backups from the priority queue per real step."""
    priority_threshold: float = 1e-6
    """Smallest priority that enters the queue."""

    def __post_init__(self) -> None:
        _number("gamma", self.gamma, 0.0, 1.0)
        _number("epsilon", self.epsilon, 0.0, 1.0)
        _number("q_init", self.q_init, -math.inf, math.inf)
        _count("planning_steps", self.planning_steps, 0)
        _positive("priority_threshold", self.priority_threshold)


@dataclass(frozen=True)
class FiniteDifferenceConfig:
    """Hyperparameters of finite-difference policy search (defaults from rlcore.policy_search)."""

    policy: str = "auto"
    """A policy name of rlcore.policy_search.POLICIES, or "auto" (chosen from the spaces)."""
    step_size: float = 0.1
    """eta of theta <- theta + eta grad R."""
    perturbation: float = 0.1
    """epsilon of Key Equation 48."""
    episodes_per_estimate: int = 2
    """Episodes averaged for each return estimate."""
    central: bool = False
    """Central instead of forward differences."""
    gamma: float = 0.99
    """The discount of the return."""

    def __post_init__(self) -> None:
        _positive("step_size", self.step_size)
        _positive("perturbation", self.perturbation)
        _count("episodes_per_estimate", self.episodes_per_estimate, 1)
        _number("gamma", self.gamma, 0.0, 1.0)


@dataclass(frozen=True)
class ReinforceConfig:
    """Hyperparameters of REINFORCE (defaults from rlcore.policy_search)."""

    policy: str = "auto"
    """A policy name of rlcore.policy_search.POLICIES, or "auto"."""
    learning_rate: float = 0.01
    """Adam's step size."""
    gamma: float = 0.99
    """The discount of the reward-to-go."""
    baseline: bool | str = True
    """True (running mean), "learned" (linear value), or False."""

    def __post_init__(self) -> None:
        _positive("learning_rate", self.learning_rate)
        _number("gamma", self.gamma, 0.0, 1.0)
        _choice("baseline", self.baseline, (True, False, "running_mean", "learned"))


@dataclass(frozen=True)
class SolverConfig:
    """Settings of an exact solver run on the environment's model."""

    gamma: float | None = None
    """Discount; None keeps the model's own (0.99 for Gymnasium's toy-text envs)."""
    tol: float = 1e-8
    """Solver tolerance."""

    def __post_init__(self) -> None:
        if self.gamma is not None:
            _number("gamma", self.gamma, 0.0, 1.0)
        _positive("tol", self.tol)


@dataclass(frozen=True)
class BanditAgentConfig:
    """Agents with no hyperparameter beyond the number of arms (UCB1, Thompson sampling)."""


@dataclass(frozen=True)
class EpsilonGreedyBanditConfig:
    """Epsilon-greedy on sample-average values."""

    epsilon: float = 0.1
    """Probability of a uniformly random arm."""

    def __post_init__(self) -> None:
        _number("epsilon", self.epsilon, 0.0, 1.0)


@dataclass(frozen=True)
class ExploreThenCommitConfig:
    """Explore-then-commit."""

    explore_steps: int = 100
    """Rounds of round-robin exploration before committing."""

    def __post_init__(self) -> None:
        _count("explore_steps", self.explore_steps, 0)


@dataclass(frozen=True)
class KLUCBConfig:
    """KL-UCB (Garivier and Cappe 2011)."""

    exploration: float = 0.0
    """c in the threshold log(t) + c log(log(t))."""

    def __post_init__(self) -> None:
        _number("exploration", self.exploration, 0.0, math.inf)


@dataclass(frozen=True)
class ThompsonConfig:
    """Thompson sampling with a Beta prior."""

    prior_successes: float = 1.0
    """alpha of the Beta prior."""
    prior_failures: float = 1.0
    """beta of the Beta prior."""

    def __post_init__(self) -> None:
        _positive("prior_successes", self.prior_successes)
        _positive("prior_failures", self.prior_failures)


@dataclass(frozen=True)
class LearnerSpec:
    """One registry row: what a learner solves, its config, and how to build it."""

    kind: Kind
    """``"mdp"`` (learner protocol), ``"bandit"`` (bandit protocol) or ``"solver"`` (exact)."""
    config_type: type[Any]
    """Frozen dataclass of the hyperparameters an experiment file may set."""
    factory: Callable[[Any, Any, int], Any]
    """``factory(env, config, seed)``: the learner (for bandits ``env`` is the bandit)."""
    summary: str
    """One line for ``rlcore experiment --list``."""
    extra: str | None = None
    """The optional dependencies it needs, as rlcore's extra (``"deep"``: torch), or None."""


def config_dict(config: Any) -> dict[str, Any]:
    """A config dataclass as a plain dict (JSON-able)."""
    return asdict(config)


def _schedule(value: Any) -> Any:
    if isinstance(value, str):
        from rlcore.tabular import parse_schedule

        return parse_schedule(value)
    return value


def _tabular(class_name: str) -> Callable[[Any, Any, int], Any]:
    def build(env: Any, config: TabularConfig, seed: int) -> Any:
        import rlcore.tabular as tabular

        cls = getattr(tabular, class_name)
        options = {**config_dict(config), "learning_rate": _schedule(config.learning_rate)}
        return cls(env, **options, seed=seed)

    return build


def _model_based(env: Any, config: ModelBasedConfig, seed: int) -> Any:
    from rlcore.model_based import ModelBasedAgent

    return ModelBasedAgent(env, **config_dict(config), seed=seed)


def _class(path: str) -> Any:
    """The class at ``"module:Name"``, imported on first use."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def _planning(path: str) -> Callable[[Any, Any, int], Any]:
    def build(env: Any, config: Any, seed: int) -> Any:
        return _class(path)(env, **config_dict(config), seed=seed)

    return build


def _deep_config(name: str) -> type[Any]:
    """A config dataclass of rlcore.deep.config (importable without torch)."""
    return getattr(importlib.import_module("rlcore.deep.config"), name)


def _solver(name: str) -> Callable[[Any, Any, int], Any]:
    def build(env: Any, config: SolverConfig, seed: int) -> Any:
        import rlcore.mdp as mdp

        return getattr(mdp, name)

    return build


def _bandit(class_name: str) -> Callable[[Any, Any, int], Any]:
    def build(env: Any, config: Any, seed: int) -> Any:
        import rlcore.bandits as bandits

        cls = getattr(bandits, class_name)
        options = config_dict(config)
        if class_name == "EpsilonGreedy":
            return cls(len(env.means), options.pop("epsilon"), seed=seed)
        return cls(len(env.means), **options, seed=seed)

    return build


#: name -> LearnerSpec: the one table experiment files are checked against.
LEARNERS: dict[str, LearnerSpec] = {
    "value-iteration": LearnerSpec(
        "solver", SolverConfig, _solver("value_iteration"), "exact: value iteration on env.mdp"
    ),
    "policy-iteration": LearnerSpec(
        "solver", SolverConfig, _solver("policy_iteration"), "exact: policy iteration on env.mdp"
    ),
    "q-learning": LearnerSpec("mdp", TabularConfig, _tabular("QLearning"), "tabular Q-learning"),
    "sarsa": LearnerSpec("mdp", TabularConfig, _tabular("Sarsa"), "tabular SARSA"),
    "expected-sarsa": LearnerSpec(
        "mdp", TabularConfig, _tabular("ExpectedSarsa"), "tabular expected SARSA"
    ),
    "model-based": LearnerSpec(
        "mdp", ModelBasedConfig, _model_based, "certainty equivalence with re-planning"
    ),
    "dyna-q": LearnerSpec(
        "mdp", PlanningConfig, _planning("rlcore.model_based.dyna:DynaQ"), "Dyna-Q"
    ),
    "prioritized-sweeping": LearnerSpec(
        "mdp",
        SweepingConfig,
        _planning("rlcore.model_based.prioritized_sweeping:PrioritizedSweeping"),
        "prioritized sweeping",
    ),
    "finite-difference": LearnerSpec(
        "mdp",
        FiniteDifferenceConfig,
        _planning("rlcore.policy_search:FiniteDifference"),
        "policy search: finite-difference gradient ascent",
    ),
    "dqn": LearnerSpec(
        "mdp",
        _deep_config("DQNConfig"),
        _planning("rlcore.deep:DQN"),
        "deep Q-learning (torch)",
        extra="deep",
    ),
    "fitted-q": LearnerSpec(
        "mdp",
        _deep_config("FittedQConfig"),
        _planning("rlcore.deep:FittedQ"),
        "fitted Q-learning (torch)",
        extra="deep",
    ),
    "reinforce": LearnerSpec(
        "mdp",
        ReinforceConfig,
        _planning("rlcore.policy_search:Reinforce"),
        "policy search: REINFORCE",
    ),
    "epsilon-greedy": LearnerSpec(
        "bandit", EpsilonGreedyBanditConfig, _bandit("EpsilonGreedy"), "bandit: epsilon-greedy"
    ),
    "explore-then-commit": LearnerSpec(
        "bandit", ExploreThenCommitConfig, _bandit("ExploreThenCommit"), "bandit: ETC"
    ),
    "ucb1": LearnerSpec("bandit", BanditAgentConfig, _bandit("UCB1"), "bandit: UCB1"),
    "kl-ucb": LearnerSpec("bandit", KLUCBConfig, _bandit("KLUCB"), "bandit: KL-UCB"),
    "thompson": LearnerSpec(
        "bandit", ThompsonConfig, _bandit("ThompsonSampling"), "bandit: Thompson sampling"
    ),
}


def learner_spec(name: str) -> LearnerSpec:
    """The registry row of ``name``, or a ValueError listing the known names."""
    try:
        return LEARNERS[name]
    except KeyError:
        known = ", ".join(sorted(LEARNERS))
        raise ValueError(f"unknown learner {name!r}; known learners: {known}") from None


def hyperparameter_names(name: str) -> tuple[str, ...]:
    """The fields of ``name``'s config dataclass."""
    return tuple(field.name for field in fields(learner_spec(name).config_type))
