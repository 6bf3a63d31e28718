"""Multi-armed and contextual bandits: agents, runners, and regret against the lower bound.

The environments live in :mod:`rlcore.envs.bandits`; every agent offers
``select(context=None) -> arm`` and ``update(arm, reward, context=None)``.

>>> from rlcore.envs.bandits import BernoulliBandit
>>> means = [0.1, 0.5, 0.9]
>>> result = run_bandit(BernoulliBandit(means), ThompsonSampling(3, seed=0), 2000, seed=0)
>>> bool(result.final_regret < 3 * lai_robbins_bound(means, 2000))
True
"""

from rlcore.bandits.action_values import EpsilonGreedy, ExploreThenCommit, Softmax
from rlcore.bandits.bounds import bernoulli_kl, kl_ucb_index, kl_ucb_indices, lai_robbins_bound
from rlcore.bandits.config import (
    EpsilonGreedyConfig,
    ExploreThenCommitConfig,
    GaussianThompsonSamplingConfig,
    KLUCBConfig,
    LinearThompsonSamplingConfig,
    LinUCBConfig,
    SoftmaxConfig,
    ThompsonSamplingConfig,
    UCB1Config,
)
from rlcore.bandits.contextual import LinearThompsonSampling, LinUCB, PerContext
from rlcore.bandits.runner import (
    BanditResult,
    BatchedBanditResult,
    regret_interval,
    run_bandit,
    run_bandit_batch,
)
from rlcore.bandits.thompson import GaussianThompsonSampling, ThompsonSampling
from rlcore.bandits.ucb import KLUCB, UCB1, ucb1_index

__all__ = [
    "KLUCB",
    "UCB1",
    "BanditResult",
    "BatchedBanditResult",
    "EpsilonGreedy",
    "EpsilonGreedyConfig",
    "ExploreThenCommit",
    "ExploreThenCommitConfig",
    "GaussianThompsonSampling",
    "GaussianThompsonSamplingConfig",
    "KLUCBConfig",
    "LinUCB",
    "LinUCBConfig",
    "LinearThompsonSampling",
    "LinearThompsonSamplingConfig",
    "PerContext",
    "Softmax",
    "SoftmaxConfig",
    "ThompsonSampling",
    "ThompsonSamplingConfig",
    "UCB1Config",
    "bernoulli_kl",
    "kl_ucb_index",
    "kl_ucb_indices",
    "lai_robbins_bound",
    "regret_interval",
    "run_bandit",
    "run_bandit_batch",
    "ucb1_index",
]
