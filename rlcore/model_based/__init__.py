"""Model-based reinforcement learning (section 13.3): the estimated model and its learners.

- :class:`TransitionCounts` and :func:`laplace_estimate`: #(s, a, s'), T-hat, R-hat, and
  the estimated MDP (``to_mdp``);
- :class:`ModelBasedAgent`: certainty equivalence, re-planning with warm-started value
  iteration, explored epsilon-greedily or by R-max optimism;
- :class:`DynaQ` and :class:`PrioritizedSweeping`: Q-learning helped by planning updates
  from the learned model, the remedies for slow reward propagation (section 13.2.8).

>>> from rlcore.envs import HallwayEnv
>>> agent = ModelBasedAgent(HallwayEnv(), gamma=0.9, exploration="rmax", known_threshold=1)
>>> agent.learn(episodes=3).episode_returns  # the +1000 found in the second episode
[1.0, 1000.0, 1000.0]
"""

from rlcore.model_based.agent import EXPLORATIONS, REPLANNING, ModelBasedAgent
from rlcore.model_based.counts import DENSE_COUNT_LIMIT, TransitionCounts, laplace_estimate
from rlcore.model_based.dyna import DynaQ
from rlcore.model_based.prioritized_sweeping import PrioritizedSweeping

__all__ = [
    "DENSE_COUNT_LIMIT",
    "EXPLORATIONS",
    "REPLANNING",
    "DynaQ",
    "ModelBasedAgent",
    "PrioritizedSweeping",
    "TransitionCounts",
    "laplace_estimate",
]
