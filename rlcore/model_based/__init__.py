"""Model-based reinforcement learning (section 13.3): the estimated model and its learners.

- :class:`TransitionCounts` and :func:`laplace_estimate`: #(s, a, s'), T-hat, R-hat, and
  the estimated MDP (``to_mdp``); :class:`EstimatedMDP`: that MDP kept up to date in place,
  row by row, as the counts grow;
- :class:`ModelBasedAgent`: certainty equivalence, re-planning with warm-started value
  iteration, explored epsilon-greedily or by R-max optimism;
- :class:`DynaQ` and :class:`PrioritizedSweeping`: Q-learning helped by planning updates
  from the learned model, the remedies for slow reward propagation (section 13.2.8);
- :class:`ModelBasedConfig`, :class:`DynaQConfig`, :class:`PrioritizedSweepingConfig`:
  each learner's hyperparameters and their defaults, declared once.

>>> from rlcore.envs import HallwayEnv
>>> agent = ModelBasedAgent(HallwayEnv(), gamma=0.9, exploration="rmax", known_threshold=1)
>>> agent.learn(episodes=3).episode_returns  # the +1000 found in the second episode
[1.0, 1000.0, 1000.0]
"""

from rlcore.model_based.agent import ModelBasedAgent
from rlcore.model_based.config import (
    EXPLORATIONS,
    REPLANNING,
    DynaQConfig,
    ModelBasedConfig,
    PrioritizedSweepingConfig,
)
from rlcore.model_based.counts import DENSE_COUNT_LIMIT, TransitionCounts, laplace_estimate
from rlcore.model_based.dyna import DynaQ
from rlcore.model_based.estimate import EstimatedMDP
from rlcore.model_based.prioritized_sweeping import PrioritizedSweeping

__all__ = [
    "DENSE_COUNT_LIMIT",
    "EXPLORATIONS",
    "REPLANNING",
    "DynaQ",
    "DynaQConfig",
    "EstimatedMDP",
    "ModelBasedAgent",
    "ModelBasedConfig",
    "PrioritizedSweeping",
    "PrioritizedSweepingConfig",
    "TransitionCounts",
    "laplace_estimate",
]
