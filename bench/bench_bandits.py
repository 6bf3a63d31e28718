"""Bandits side by side with MABWiser, in one run: decisions per second and regret.

    python bench/bench_bandits.py            # the full comparison (several minutes)
    python bench/bench_bandits.py --quick    # a smoke run (seconds)

On the 10-armed Bernoulli problem with means linspace(0.1, 0.9, 10) it measures
- the online loop (select, pull, update one at a time) of rlcore and of MABWiser's
  predict / partial_fit, for epsilon-greedy (0.1), UCB1 and Thompson sampling;
- rlcore's batched mode (many seeds at once as arrays) per decision;
- the time of 1000 seeds x 100,000 rounds of batched Thompson sampling (full run only);
- the mean regret at T = 10,000 and 100,000 beside the Lai-Robbins bound.
Ratios are rlcore / MABWiser on the same machine in the same run.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from mabwiser.mab import MAB, LearningPolicy

from rlcore.bandits import (
    KLUCB,
    UCB1,
    EpsilonGreedy,
    ThompsonSampling,
    lai_robbins_bound,
    regret_interval,
    run_bandit,
    run_bandit_batch,
)
from rlcore.envs.bandits import BernoulliBandit

MEANS = np.linspace(0.1, 0.9, 10)
ARMS = len(MEANS)

RLCORE: dict[str, Callable[[int], Any]] = {
    "epsilon-greedy": lambda seed: EpsilonGreedy(ARMS, 0.1, seed=seed),
    "ucb1": lambda seed: UCB1(ARMS, seed=seed),
    "thompson": lambda seed: ThompsonSampling(ARMS, seed=seed),
    "kl-ucb": lambda seed: KLUCB(ARMS, seed=seed),
}
MABWISER: dict[str, Callable[[], Any]] = {
    "epsilon-greedy": lambda: LearningPolicy.EpsilonGreedy(epsilon=0.1),
    "ucb1": lambda: LearningPolicy.UCB1(alpha=1.0),
    "thompson": lambda: LearningPolicy.ThompsonSampling(),
}


def mabwiser_run(name: str, horizon: int, seed: int) -> tuple[float, float]:
    """Play MABWiser's predict/partial_fit loop; return (decisions per second, final regret)."""
    rng = np.random.default_rng(seed)
    mab = MAB(arms=list(range(ARMS)), learning_policy=MABWISER[name](), seed=seed)
    first = [float(rng.random() < mean) for mean in MEANS]  # one pull of each arm to fit on
    mab.fit(decisions=list(range(ARMS)), rewards=first)
    regret = float((MEANS.max() - MEANS).sum())
    start = time.perf_counter()
    for _ in range(horizon - ARMS):
        arm = mab.predict()
        reward = float(rng.random() < MEANS[arm])
        mab.partial_fit([arm], [reward])
        regret += MEANS.max() - MEANS[arm]
    return (horizon - ARMS) / (time.perf_counter() - start), regret


def rlcore_online_rate(name: str, decisions: int) -> float:
    env = BernoulliBandit(MEANS)
    agent = RLCORE[name](0)
    start = time.perf_counter()
    run_bandit(env, agent, decisions, seed=0)
    return decisions / (time.perf_counter() - start)


def rlcore_batched_rate(name: str, seeds: int, horizon: int) -> float:
    env = BernoulliBandit(MEANS)
    start = time.perf_counter()
    run_bandit_batch(env, RLCORE[name](0), horizon, num_seeds=seeds, block_size=seeds)
    return seeds * horizon / (time.perf_counter() - start)


def speed_table(args: argparse.Namespace) -> None:
    print(f"\n{'agent':<16}{'MABWiser/s':>12}{'online/s':>12}{'x':>8}{'batched/s':>14}{'x':>9}")
    for name in MABWISER:
        mab_rate, _ = mabwiser_run(name, args.mabwiser_decisions, seed=0)
        online = rlcore_online_rate(name, args.online_decisions)
        batched = rlcore_batched_rate(name, args.batch_seeds, args.batch_horizon)
        print(f"{name:<16}{mab_rate:>12,.0f}{online:>12,.0f}{online / mab_rate:>8.1f}"
              f"{batched:>14,.0f}{batched / mab_rate:>9.0f}")
    online = rlcore_online_rate("kl-ucb", args.online_decisions // 4)
    batched = rlcore_batched_rate("kl-ucb", args.batch_seeds // 4, args.batch_horizon)
    print(f"{'kl-ucb':<16}{'-':>12}{online:>12,.0f}{'-':>8}{batched:>14,.0f}{'-':>9}")


def regret_table(args: argparse.Namespace) -> None:
    env = BernoulliBandit(MEANS)
    for horizon in args.horizons:
        bound = lai_robbins_bound(MEANS, horizon)
        print(f"\nregret at T={horizon:,} (Lai-Robbins {bound:.1f}); rlcore over "
              f"{args.regret_seeds} seeds, MABWiser over {args.mabwiser_seeds}")
        print(f"{'agent':<16}{'rlcore':>10}{'95% interval':>20}{'/ bound':>9}{'MABWiser':>10}")
        for name in RLCORE:
            result = run_bandit_batch(env, RLCORE[name](0), horizon, num_seeds=args.regret_seeds)
            mean, low, high = regret_interval(result.final_regret)
            mab = "-"
            if name in MABWISER and args.mabwiser_seeds:
                runs = [mabwiser_run(name, horizon, seed)[1] for seed in range(args.mabwiser_seeds)]
                mab = f"{np.mean(runs):.1f}"
            print(f"{name:<16}{mean:>10.1f}{f'[{low:.1f}, {high:.1f}]':>20}{mean / bound:>9.2f}"
                  f"{mab:>10}")


def thompson_thousand_seeds(workers: int) -> None:
    env = BernoulliBandit(MEANS)
    start = time.perf_counter()
    result = run_bandit_batch(env, ThompsonSampling(ARMS), 100_000, num_seeds=1000,
                              block_size=500, workers=workers)
    elapsed = time.perf_counter() - start
    print(f"\n1000 seeds x 100,000 rounds of Thompson sampling, {workers} worker(s): "
          f"{elapsed:.1f} s (mean regret {result.final_regret.mean():.1f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--mabwiser-seeds", type=int, default=None,
                        help="MABWiser seeds per regret cell (default 2: its loop is slow)")
    args = parser.parse_args()
    requested = args.mabwiser_seeds
    if args.quick:
        args.mabwiser_decisions, args.online_decisions = 1000, 10_000
        args.batch_seeds, args.batch_horizon = 200, 500
        args.horizons, args.regret_seeds, args.mabwiser_seeds = [2_000], 20, 1
    else:
        args.mabwiser_decisions, args.online_decisions = 10_000, 200_000
        args.batch_seeds, args.batch_horizon = 2000, 2000
        args.horizons, args.regret_seeds, args.mabwiser_seeds = [10_000, 100_000], 100, 2
    if requested is not None:
        args.mabwiser_seeds = requested
    print(f"10-armed Bernoulli bandit, means {np.round(MEANS, 3).tolist()}")
    speed_table(args)
    regret_table(args)
    if not args.quick:
        thompson_thousand_seeds(args.workers)


if __name__ == "__main__":
    main()
