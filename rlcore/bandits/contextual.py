"""Contextual bandit agents: one bandit per context, and linear models of the reward.

>>> import numpy as np
>>> agent = LinUCB(num_arms=2, dimension=2, alpha=1.0)
>>> for _ in range(20):
...     agent.update(0, 1.0, context=np.array([1.0, 0.0]))
...     agent.update(1, 1.0, context=np.array([0.0, 1.0]))
>>> agent.select(context=np.array([0.0, 1.0]))
1
"""

from __future__ import annotations

import os
from collections.abc import Callable, Hashable
from typing import Any, ClassVar

import numpy as np

from rlcore.bandits.config import LinearThompsonSamplingConfig, LinUCBConfig
from rlcore.bandits.persistence import SavableAgent, check_restored_arrays
from rlcore.protocols import BanditAgent
from rlcore.saving import load_file, save_file
from rlcore.seeding import generator_from_state, generator_state, make_rng
from rlcore.validation import check_integer

__all__ = ["LinUCB", "LinearThompsonSampling", "PerContext"]


class PerContext:
    """The chapter's contextual bandit agent: an independent bandit agent for each context.

    ``agent_factory(context)`` builds the agent for a context the first time it is seen, e.g.
    ``PerContext(lambda context: UCB1(3, seed=context))``; contexts are hashable (ints for
    :class:`~rlcore.envs.bandits.ContextualBandit`). ``select(context)`` and
    ``update(arm, reward, context)`` go to that context's agent.
    """

    def __init__(self, agent_factory: Callable[[Any], BanditAgent]) -> None:
        if not callable(agent_factory):
            raise ValueError(f"agent_factory must be callable; got {agent_factory!r}")
        self.agent_factory = agent_factory
        self.agents: dict[Hashable, BanditAgent] = {}

    def agent_for(self, context: Hashable) -> BanditAgent:
        """Return the agent of ``context``, building it on first sight."""
        if context is None:
            raise ValueError("PerContext needs a context for every select and update; got None")
        if isinstance(context, np.integer):
            context = int(context)
        agent = self.agents.get(context)
        if agent is None:
            agent = self.agents[context] = self.agent_factory(context)
        return agent

    def select(self, context: Hashable = None) -> int:
        """Return the arm that ``context``'s agent selects."""
        return self.agent_for(context).select()

    def update(self, arm: int, reward: float, context: Hashable = None) -> None:
        """Pass the round's outcome to ``context``'s agent."""
        self.agent_for(context).update(arm, reward)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save every context's agent (each must be savable) to one file."""
        arrays: dict[str, np.ndarray] = {}
        contexts: list[dict[str, Any]] = []
        for index, (context, agent) in enumerate(self.agents.items()):
            if not isinstance(agent, SavableAgent) or not isinstance(context, (int, str)):
                raise TypeError(f"cannot save context {context!r}'s agent {agent!r}")
            agent_arrays, state = agent.state()
            arrays.update({f"{index}/{name}": value for name, value in agent_arrays.items()})
            contexts.append({"context": context, "agent": type(agent).__name__, "state": state})
        save_file(path, arrays, learner="PerContext", config={}, state={"contexts": contexts})

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], agent_factory: Callable[[Any], BanditAgent]
    ) -> PerContext:
        """Load what :meth:`save` wrote, rebuilding each context's agent with ``agent_factory``.

        Each context's agent is sized by ``agent_factory`` (the caller's), and its saved
        arrays must match the agent's own names and shapes.
        """
        saved = load_file(path, learner="PerContext")
        per_context = cls(agent_factory)
        with saved.reading():
            for index, entry in enumerate(saved.state["contexts"]):
                context = entry["context"]
                if not isinstance(context, (int, str)) or isinstance(context, bool):
                    raise ValueError(f"a saved context must be an int or a string; got {context!r}")
                agent = per_context.agent_for(context)
                if type(agent).__name__ != entry["agent"] or not isinstance(agent, SavableAgent):
                    raise saved.error(
                        f"context {context!r} was saved with a {entry['agent']}; the factory "
                        f"makes a {type(agent).__name__}"
                    )
                prefix = f"{index}/"
                check_restored_arrays(saved, agent.state()[0], prefix)
                agent.restore(saved.arrays_under(prefix), entry["state"])
        return per_context


class _LinearModel(SavableAgent):
    """Per-arm ridge regression: A_a = lambda I + sum x x^T, b_a = sum r x, theta_a = A_a^-1 b_a."""

    sizing_axes = (("dimension", 1),)

    def __init__(
        self, num_arms: int, dimension: int, seed: int, config: Any, settings: dict[str, Any]
    ) -> None:
        super().__init__(num_arms, seed=seed, config=config, settings=settings)
        self.dimension = check_integer(dimension, "dimension", minimum=1)
        self.rng = make_rng(self.seed)
        self.arm_order = self.rng.permutation(self.num_arms)
        identity = np.eye(self.dimension) / self.config.regularization
        self.inverse_covariances = np.repeat(identity[None], self.num_arms, axis=0)
        self.reward_vectors = np.zeros((self.num_arms, self.dimension))
        self.theta = np.zeros((self.num_arms, self.dimension))

    def _features(self, context: Any) -> np.ndarray:
        features = np.asarray(context, dtype=float) if context is not None else None
        if features is None or features.shape != (self.dimension,):
            shape = None if features is None else features.shape
            raise ValueError(
                f"context must be a feature vector of shape ({self.dimension},); got {shape}"
            )
        return features

    def _means_and_widths(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return theta_a . x and sqrt(x^T A_a^-1 x) for every arm."""
        projected = self.inverse_covariances @ features
        return self.theta @ features, np.sqrt(np.maximum(projected @ features, 0.0))

    def _best(self, scores: np.ndarray) -> int:
        return int(self.arm_order[int(np.argmax(scores[self.arm_order]))])

    def update(self, arm: int, reward: float, context: Any = None) -> None:
        """Add (x, reward) to ``arm``'s regression (Sherman-Morrison update of A_a^-1)."""
        check_integer(arm, "arm", 0, self.num_arms - 1)
        features = self._features(context)
        inverse = self.inverse_covariances[arm]
        projected = inverse @ features
        inverse -= np.outer(projected, projected) / (1.0 + features @ projected)
        self.reward_vectors[arm] += reward * features
        self.theta[arm] = inverse @ self.reward_vectors[arm]

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The regressions, the priority order and the generator's state."""
        arrays = {
            "inverse_covariances": self.inverse_covariances, "reward_vectors": self.reward_vectors,
            "theta": self.theta, "arm_order": self.arm_order,
        }
        return arrays, {"rng": generator_state(self.rng)}

    def restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        for name in ("inverse_covariances", "reward_vectors", "theta", "arm_order"):
            setattr(self, name, arrays[name].copy())
        self.rng = generator_from_state(metadata["rng"])


class LinUCB(_LinearModel):
    """LinUCB (disjoint model): pull argmax_a theta_a . x + alpha sqrt(x^T A_a^-1 x).

    ``context`` is the feature vector x, shape (d,). Ties go to a random priority order
    drawn from ``seed``. Settings and their defaults: :class:`~rlcore.bandits.LinUCBConfig`
    (``alpha`` may also be given as the third positional argument). Reference: Li, Chu,
    Langford and Schapire, "A contextual-bandit approach to personalized news article
    recommendation", WWW 2010, algorithm 1.
    """

    config_class: ClassVar[type[Any]] = LinUCBConfig
    config: LinUCBConfig

    def __init__(
        self,
        num_arms: int,
        dimension: int,
        alpha: float | None = None,
        *,
        seed: int = 0,
        config: LinUCBConfig | None = None,
        **settings: Any,
    ) -> None:
        if alpha is not None:
            settings["alpha"] = alpha
        super().__init__(num_arms, dimension, seed, config, settings)

    def select(self, context: Any = None) -> int:
        """Return the arm with the highest upper confidence bound for feature vector ``context``."""
        means, widths = self._means_and_widths(self._features(context))
        return self._best(means + self.config.alpha * widths)


class LinearThompsonSampling(_LinearModel):
    """Linear Thompson sampling: theta~_a ~ N(theta_a, v^2 A_a^-1), pull argmax_a theta~_a . x.

    With a separate model per arm, theta~_a . x ~ N(theta_a . x, v^2 x^T A_a^-1 x), which is
    what is drawn. Settings and their defaults:
    :class:`~rlcore.bandits.LinearThompsonSamplingConfig` (``scale`` v may also be given as
    the third positional argument). Reference: Agrawal and Goyal, "Thompson sampling for
    contextual bandits with linear payoffs", ICML 2013.
    """

    config_class: ClassVar[type[Any]] = LinearThompsonSamplingConfig
    config: LinearThompsonSamplingConfig

    def __init__(
        self,
        num_arms: int,
        dimension: int,
        scale: float | None = None,
        *,
        seed: int = 0,
        config: LinearThompsonSamplingConfig | None = None,
        **settings: Any,
    ) -> None:
        if scale is not None:
            settings["scale"] = scale
        super().__init__(num_arms, dimension, seed, config, settings)

    def select(self, context: Any = None) -> int:
        """Return the arm with the highest sampled reward for feature vector ``context``."""
        means, widths = self._means_and_widths(self._features(context))
        noise = self.rng.standard_normal(self.num_arms)
        return self._best(means + self.config.scale * widths * noise)
