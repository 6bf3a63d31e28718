"""The sample-efficiency comparison of docs/model_based.md, as code the tests run.

For each problem and learner, over many seeds, one run of a fixed step budget measures
the chapter's two ways to judge a learner, exactly (:class:`rlcore.evaluation.ExactDiagnostics`):

- how long it takes: the environment steps until the greedy policy is within ``epsilon``
  (0.05) of V*(s0), checked every ``budget / 100`` steps; a run that never gets there
  counts as the whole budget, so a mean over such runs is a lower bound (shown with >=);
- how much it earns while learning: the undiscounted reward of the episodes it finished
  within the budget.

Means come with 95 percent confidence intervals, mean +/- t(0.975, n - 1) s / sqrt(n).
``python -m rlcore.experiments.model_based_comparison`` prints the full table (20 seeds).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

from rlcore.envs import HallwayEnv, RandomMDPEnv
from rlcore.evaluation.diagnostics import ExactDiagnostics, model_of
from rlcore.model_based.agent import ModelBasedAgent
from rlcore.model_based.dyna import DynaQ
from rlcore.model_based.prioritized_sweeping import PrioritizedSweeping
from rlcore.tabular import QLearning

__all__ = [
    "LEARNERS",
    "PROBLEMS",
    "Comparison",
    "Problem",
    "RunResult",
    "run_one",
    "sample_efficiency_table",
]


@dataclass(frozen=True)
class Problem:
    """One environment of the comparison."""

    make_env: Callable[[], gym.Env[Any, Any]]
    """A fresh environment."""
    gamma: float
    """The discount every learner uses and the reference is solved at."""
    budget: int
    """Environment steps per run."""


def _hallway(length: int, step_reward: float) -> Callable[[], gym.Env[Any, Any]]:
    return lambda: HallwayEnv(length, step_reward=step_reward, max_episode_steps=100)


#: name -> problem: the hallway (lengths 4 and 10, step reward 0 and -1), FrozenLake 8x8
#: (slippery) and a random 100-state MDP (4 actions, 5 successors per pair).
PROBLEMS: dict[str, Problem] = {
    "hallway-4": Problem(_hallway(4, 0.0), 0.9, 2_000),
    "hallway-4, step -1": Problem(_hallway(4, -1.0), 0.9, 2_000),
    "hallway-10": Problem(_hallway(10, 0.0), 0.9, 5_000),
    "hallway-10, step -1": Problem(_hallway(10, -1.0), 0.9, 5_000),
    "FrozenLake 8x8": Problem(lambda: gym.make("FrozenLake8x8-v1"), 0.99, 50_000),
    "random MDP, 100 states": Problem(
        lambda: RandomMDPEnv(100, 4, branching=5, seed=0, max_episode_steps=100), 0.95, 20_000
    ),
}

Builder = Callable[[gym.Env[Any, Any], float, float, int], Any]
"""``build(env, gamma, max_reward, seed) -> learner``."""

#: name -> learner, each with its defaults (epsilon = 0.1 for the epsilon-greedy ones).
LEARNERS: dict[str, Builder] = {
    "Q-learning": lambda env, gamma, r_max, seed: QLearning(env, gamma=gamma, seed=seed),
    "model-based, epsilon-greedy": lambda env, gamma, r_max, seed: ModelBasedAgent(
        env, gamma=gamma, seed=seed
    ),
    "model-based, R-max": lambda env, gamma, r_max, seed: ModelBasedAgent(
        env, gamma=gamma, exploration="rmax", max_reward=r_max, seed=seed
    ),
    "Dyna-Q": lambda env, gamma, r_max, seed: DynaQ(env, gamma=gamma, seed=seed),
    "prioritized sweeping": lambda env, gamma, r_max, seed: PrioritizedSweeping(
        env, gamma=gamma, seed=seed
    ),
}


@dataclass(frozen=True)
class RunResult:
    """One run: steps to epsilon-optimal (None: not within the budget) and reward earned."""

    steps_to_optimal: int | None
    reward_while_learning: float


def run_one(
    problem: str, learner: str, seed: int, *, scale: float = 1.0, epsilon: float = 0.05
) -> RunResult:
    """Run ``learner`` on ``problem`` for ``scale`` times its budget with ``seed``."""
    if problem not in PROBLEMS or learner not in LEARNERS:
        unknown, known = (problem, PROBLEMS) if problem not in PROBLEMS else (learner, LEARNERS)
        raise ValueError(f"unknown name {unknown!r}; known: {', '.join(known)}")
    setting = PROBLEMS[problem]
    env = setting.make_env()
    budget = max(100, int(setting.budget * scale))
    every = max(1, budget // 100)
    diagnostics = ExactDiagnostics(env, every=every, epsilon=epsilon, gamma=setting.gamma)
    max_reward = float(np.max(model_of(env).rewards))
    agent = LEARNERS[learner](env, setting.gamma, max_reward, seed)
    agent.learn(budget, callback=diagnostics)
    return RunResult(diagnostics.first_epsilon_optimal_step, float(np.sum(agent.episode_returns)))


def _interval(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half-width of the 95 percent t interval)."""
    array = np.asarray(values, dtype=np.float64)
    if array.size < 2:
        return float(array.mean()), float("nan")
    half = stats.t.ppf(0.975, array.size - 1) * array.std(ddof=1) / math.sqrt(array.size)
    return float(array.mean()), float(half)


@dataclass(frozen=True)
class Comparison:
    """The table: ``results[problem][learner]`` lists one RunResult per seed."""

    results: dict[str, dict[str, list[RunResult]]]
    budgets: dict[str, int]
    seeds: int

    def to_markdown(self) -> str:
        """The table as Markdown, one row per (problem, learner)."""
        lines = [
            "| problem (budget) | learner | steps to 0.05-optimal | reached "
            "| reward while learning |",
            "| --- | --- | ---: | ---: | ---: |",
        ]
        for problem, by_learner in self.results.items():
            for learner, runs in by_learner.items():
                steps = [
                    self.budgets[problem] if run.steps_to_optimal is None else run.steps_to_optimal
                    for run in runs
                ]
                reached = sum(run.steps_to_optimal is not None for run in runs)
                mean, half = _interval(steps)
                bound = ">= " if reached < len(runs) else ""
                reward, reward_half = _interval([run.reward_while_learning for run in runs])
                lines.append(
                    f"| {problem} ({self.budgets[problem]}) | {learner} | {bound}{mean:.0f} "
                    f"+/- {half:.0f} | {reached}/{len(runs)} | {reward:.4g} +/- {reward_half:.2g} |"
                )
        return "\n".join(lines)


def _task(arguments: tuple[str, str, int, float]) -> RunResult:
    problem, learner, seed, scale = arguments
    return run_one(problem, learner, seed, scale=scale)


def sample_efficiency_table(
    *,
    seeds: int = 20,
    scale: float = 1.0,
    problems: Sequence[str] | None = None,
    learners: Sequence[str] | None = None,
    workers: int = 1,
) -> Comparison:
    """Run every (problem, learner) with seeds 0..seeds-1; budgets scaled by ``scale``.

    ``workers > 1`` runs the runs in that many processes (the results do not depend on it).
    """
    problems = list(PROBLEMS) if problems is None else list(problems)
    learners = list(LEARNERS) if learners is None else list(learners)
    tasks = [
        (problem, name, seed, scale)
        for problem in problems
        for name in learners
        for seed in range(seeds)
    ]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            outcomes = list(pool.map(_task, tasks, chunksize=1))
    else:
        outcomes = [_task(task) for task in tasks]
    results: dict[str, dict[str, list[RunResult]]] = {
        problem: {name: [] for name in learners} for problem in problems
    }
    for (problem, learner, _, _), outcome in zip(tasks, outcomes, strict=True):
        results[problem][learner].append(outcome)
    budgets = {p: max(100, int(PROBLEMS[p].budget * scale)) for p in problems}
    return Comparison(results, budgets, seeds)


if __name__ == "__main__":  # pragma: no cover - the docs' full table
    import sys

    workers = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    print(sample_efficiency_table(workers=workers).to_markdown())
