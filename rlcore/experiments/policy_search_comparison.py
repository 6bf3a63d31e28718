"""Concept 49, measured: where policy search works best, against Q-learning.

Three experiments, each a function returning rows that ``docs/policy_search.md`` prints
(the page's tables come from :func:`concept_49_tables`; the tests run small versions):

- :func:`cartpole_rows`: CartPole-v1, where a small, known policy form (linear in the
  observation) is enough: finite differences and REINFORCE with the linear softmax policy
  against tabular Q-learning on a discretised observation. Episodes and steps until a
  10-episode greedy evaluation every ``every`` steps first reaches 475.
- :func:`tabular_rows`: tabular problems, scored exactly (:class:`ExactReference`):
  episodes until the greedy policy is optimal, V*(s0) - V^pi(s0) < 1e-9.
- :func:`dimension_rows`: finite differences against REINFORCE as theta grows: chains of
  n states, P = 2 n parameters, (P + 1) m episodes per finite-difference gradient.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.envs import ChainEnv, HallwayEnv
from rlcore.evaluation.metrics import ExactReference
from rlcore.policy_search.finite_difference import FiniteDifference
from rlcore.policy_search.reinforce import Reinforce
from rlcore.tabular import QLearning

__all__ = [
    "DiscretizedCartPole",
    "cartpole_rows",
    "concept_49_tables",
    "dimension_rows",
    "greedy_return",
    "tabular_rows",
]

Factory = Callable[[gym.Env[Any, Any], int], Any]


class DiscretizedCartPole(gym.ObservationWrapper[int, Any, Any]):
    """CartPole with its observation cut into bins: Discrete(prod(bins)) for Q-learning.

    Bins per coordinate (position, velocity, angle, angular velocity) split
    [-limit, limit] evenly; values outside fall in the end bins.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        bins: Sequence[int] = (3, 3, 6, 6),
        limits: Sequence[float] = (2.4, 3.0, 0.21, 3.0),
    ) -> None:
        super().__init__(env)
        pairs = zip(bins, limits, strict=True)
        self.edges = [np.linspace(-limit, limit, n + 1)[1:-1] for n, limit in pairs]
        self.bins = tuple(int(n) for n in bins)
        self.observation_space = gym.spaces.Discrete(int(np.prod(self.bins)))  # type: ignore[assignment]

    def observation(self, observation: Any) -> int:
        """The bin index, row-major over the four coordinates."""
        index = 0
        for value, edges, count in zip(observation, self.edges, self.bins, strict=True):
            index = index * count + int(np.searchsorted(edges, value))
        return index


def greedy_return(predict: Callable[[Any], Any], env: gym.Env[Any, Any], episodes: int) -> float:
    """Mean undiscounted return of ``predict`` over seeded episodes."""
    totals = []
    for index in range(episodes):
        observation, _ = env.reset(seed=1_000_000 + index)
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(predict(observation))
            total += float(reward)
            done = terminated or truncated
        totals.append(total)
    return float(np.mean(totals))


def _solve(learner: Any, evaluation_env: gym.Env[Any, Any], budget: int, every: int,
           target: float) -> tuple[int, int] | None:
    """(steps, episodes) at the first greedy evaluation >= target, or None."""
    for stop in range(every, budget + 1, every):
        if learner.num_timesteps < stop:
            learner.learn(stop - learner.num_timesteps)
        if greedy_return(learner.predict, evaluation_env, 10) >= target:
            return learner.num_timesteps, len(learner.episode_returns)
    return None


def _summary(name: str, results: list[tuple[int, int] | None]) -> list[Any]:
    solved = [r for r in results if r is not None]
    if not solved:
        return [name, f"0/{len(results)}", "-", "-"]
    steps = int(statistics.median(r[0] for r in solved))
    episodes = int(statistics.median(r[1] for r in solved))
    return [name, f"{len(solved)}/{len(results)}", steps, episodes]


def cartpole_rows(
    seeds: Sequence[int] = range(5), budget: int = 100_000, every: int = 5_000,
    target: float = 475.0,
) -> list[list[Any]]:
    """[method, solved seeds, median steps, median episodes] on CartPole-v1."""
    def discretised(seed: int) -> Any:
        env = DiscretizedCartPole(gym.make("CartPole-v1"))
        return QLearning(env, learning_rate=0.1, gamma=0.99, epsilon=0.1, seed=seed)

    methods: dict[str, Callable[[int], Any]] = {
        "finite differences, linear softmax": lambda seed: FiniteDifference(
            gym.make("CartPole-v1"), "linear_softmax", seed=seed),
        "REINFORCE, linear softmax": lambda seed: Reinforce(
            gym.make("CartPole-v1"), "linear_softmax", learning_rate=0.05, seed=seed),
        "Q-learning, 324 bins": discretised,
    }
    rows = []
    for name, make in methods.items():
        results = []
        for seed in seeds:
            learner = make(seed)
            evaluation = gym.make("CartPole-v1")
            if isinstance(learner, QLearning):
                evaluation = DiscretizedCartPole(evaluation)
            results.append(_solve(learner, evaluation, budget, every, target))
        rows.append(_summary(name, results))
    return rows


def _optimal_after(learner: Any, reference: ExactReference, chunk: int,
                   max_episodes: int) -> tuple[int, int] | None:
    """(episodes, steps) when the greedy policy first has an exact gap < 1e-9, or None."""
    while len(learner.episode_returns) < max_episodes:
        learner.learn(episodes=chunk)
        if reference.gap(learner.policy()) < 1e-9:  # the greedy (S,) policy
            return len(learner.episode_returns), learner.num_timesteps
    return None


def tabular_methods(gamma: float) -> dict[str, Factory]:
    """The three learners of the tabular comparison, at the MDP's discount."""
    return {
        "finite differences": lambda env, seed: FiniteDifference(
            env, "tabular_softmax", step_size=1.0, gamma=gamma, seed=seed),
        "REINFORCE": lambda env, seed: Reinforce(
            env, "tabular_softmax", learning_rate=0.1, gamma=gamma, seed=seed),
        "Q-learning": lambda env, seed: QLearning(
            env, learning_rate=0.5, gamma=gamma, epsilon=0.2, seed=seed),
    }


def tabular_rows(
    seeds: Sequence[int] = range(5), max_episodes: int = 2_000, chunk: int = 10
) -> list[list[Any]]:
    """[problem, method, optimal seeds, median episodes, median steps], scored exactly."""
    problems: dict[str, Callable[[], gym.Env[Any, Any]]] = {
        "chain, 6 states": lambda: ChainEnv(6),
        "hallway, 4 states": lambda: HallwayEnv(max_episode_steps=50),
    }
    rows = []
    for problem, make_env in problems.items():
        reference = ExactReference(make_env().unwrapped.mdp)  # type: ignore[attr-defined]
        for method, make in tabular_methods(reference.mdp.gamma).items():
            results = [
                _optimal_after(make(make_env(), seed), reference, chunk, max_episodes)
                for seed in seeds
            ]
            rows.append([problem, *_summary(method, results)])
    return rows


def dimension_rows(
    sizes: Sequence[int] = (4, 8, 16), seeds: Sequence[int] = range(3),
    max_episodes: int = 20_000,
) -> list[list[Any]]:
    """[states, P, method, optimal seeds, median episodes, median steps] on chains."""
    rows = []
    for size in sizes:
        reference = ExactReference(ChainEnv(size, max_episode_steps=4 * size).mdp)
        methods = tabular_methods(reference.mdp.gamma)
        for method in ("finite differences", "REINFORCE"):
            results = []
            for seed in seeds:
                learner = methods[method](ChainEnv(size, max_episode_steps=4 * size), seed)
                chunk = getattr(learner, "episodes_per_gradient", 10)
                results.append(_optimal_after(learner, reference, chunk, max_episodes))
            rows.append([size, 2 * size, *_summary(method, results)])
    return rows


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    cells = [[str(value) for value in row] for row in rows]
    widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(headers)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + " |"]
    lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in cells:
        lines.append("| " + " | ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)) + " |")
    return "\n".join(lines)


def concept_49_tables(*, quick: bool = False, cartpole: bool = True) -> str:
    """The three tables as Markdown; ``quick`` runs the small versions the tests run."""
    seeds = range(2) if quick else range(5)
    parts = []
    if cartpole:
        rows = cartpole_rows(seeds, budget=10_000 if quick else 100_000)
        parts.append(_table(["CartPole-v1", "reached 475", "median steps", "median episodes"],
                            rows))
    rows = tabular_rows(seeds, max_episodes=200 if quick else 2_000)
    parts.append(_table(["problem", "method", "optimal", "median episodes", "median steps"],
                        rows))
    rows = dimension_rows((4, 6) if quick else (4, 8, 16), range(2) if quick else range(3),
                          max_episodes=500 if quick else 20_000)
    parts.append(_table(["chain states", "P", "method", "optimal", "median episodes",
                         "median steps"], rows))
    return "\n\n".join(parts)
