"""Model-based benchmarks: re-planning cost per step, before and after in-place updates.

    python bench/bench_model_based.py            # full: 100, 10^3, 10^4 states; 20-seed table
    python bench/bench_model_based.py --quick    # smoke run: small sizes, 2 seeds, short budgets
    python bench/bench_model_based.py --skip-table   # only the re-planning costs

Re-planning, on a random MDP (4 actions, 5 successors per pair) of which 5 transitions per
pair have been observed:

1. The agent. ``ModelBasedAgent(replan="interval")`` re-plans after every step: each step
   one more transition is learned (``agent.update``: count it, re-plan, warm-started value
   iteration to planning_tol 1e-6). "before" is the agent as it was, which rebuilt and
   validated the estimated MDP (``TransitionCounts.to_mdp``) for every re-plan
   (:class:`RebuildingAgent`, kept here for the comparison); "after" is the agent, whose
   :class:`~rlcore.model_based.EstimatedMDP` rewrites in place the rows of the pairs
   observed since the last re-plan. Both learn the same transitions, alternately, and their
   Q-values are checked to be identical after every step.
2. Where the time goes, on the counts alone (maximum likelihood), with the same observed
   transitions as the agents: building the model (rebuild vs in-place refresh, their arrays
   checked equal), then solving it warm-started from the previous values, or cold from V = 0.

Times are medians over the steps; the machine may be shared, so compare the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np

from rlcore.envs import TabularEnv, random_mdp
from rlcore.experiments.model_based_comparison import sample_efficiency_table
from rlcore.mdp import TabularMDP, value_iteration
from rlcore.model_based import EstimatedMDP, ModelBasedAgent, TransitionCounts

TOL = 1e-6
GAMMA = 0.95
ACTIONS = 4


class RebuildingAgent(ModelBasedAgent):
    """The agent before in-place updates: the estimated MDP rebuilt for every re-plan."""

    @property
    def estimated_mdp(self) -> TabularMDP:
        """``model.to_mdp(...)``, built and validated whole, as ``replan`` did."""
        return self.model.to_mdp(
            self.gamma,
            smoothing=self.smoothing,
            default_reward=self.config.default_reward,
            unknown=self.unknown_pairs(),
            unknown_reward=self.max_reward,
        )


def _sample(mdp: TabularMDP, row: int, rng: np.random.Generator) -> int:
    matrix = mdp.transition_matrix
    start, end = matrix.indptr[row], matrix.indptr[row + 1]
    probabilities = matrix.data[start:end]
    index = int(np.searchsorted(np.cumsum(probabilities), rng.random() * probabilities.sum()))
    return int(matrix.indices[start + min(index, end - start - 1)])


def _transition(mdp: TabularMDP, row: int, rng: np.random.Generator) -> tuple[int, int, float, int]:
    state, action = divmod(row, mdp.num_actions)
    return state, action, float(mdp.rewards[state, action]), _sample(mdp, row, rng)


def _observed(truth: TabularMDP, counts: TransitionCounts, rng: np.random.Generator) -> None:
    """Five observed transitions of every pair."""
    for row in range(truth.num_states * truth.num_actions):
        for _ in range(5):
            state, action, reward, next_state = _transition(truth, row, rng)
            counts.observe(state, action, reward, next_state)


def _timed(function: Any) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def agent_replanning(num_states: int, steps: int) -> dict[str, float]:
    """Milliseconds per step of ``agent.update`` (count, re-plan), before and after."""
    truth = random_mdp(num_states, ACTIONS, gamma=GAMMA, branching=5, seed=0)
    agents = {}
    for name, cls in (("before", RebuildingAgent), ("after", ModelBasedAgent)):
        agent = cls(TabularEnv(truth), gamma=GAMMA, replan="interval")
        _observed(truth, agent.model, np.random.default_rng(0))
        agent.replan()
        agents[name] = agent
    times: dict[str, list[float]] = {"before": [], "after": []}
    sweeps = []
    rng = np.random.default_rng(1)
    for step in range(steps):
        transition = _transition(truth, int(rng.integers(num_states * ACTIONS)), rng)
        for name in ("before", "after") if step % 2 else ("after", "before"):
            agent = agents[name]
            times[name].append(_timed(lambda agent=agent, t=transition: agent.update(*t, False)))
        if not np.array_equal(agents["before"].q_values, agents["after"].q_values):
            raise AssertionError(f"the agents' Q-values differ after step {step}")
        sweeps.append(agents["after"].planning_sweeps)
    before, after = (1e3 * statistics.median(times[name]) for name in ("before", "after"))
    return {
        "states": num_states,
        "model": "sparse" if agents["after"].estimated_mdp.is_sparse else "dense",
        "sweeps/step": statistics.median(np.diff(sweeps).tolist()) if steps > 1 else 0,
        "before ms/step": before,
        "after ms/step": after,
        "before / after": before / after,
    }


def model_replanning(num_states: int, steps: int) -> dict[str, float]:
    """Where a re-plan's time goes: building the model (two ways), warm and cold solves."""
    truth = random_mdp(num_states, ACTIONS, gamma=GAMMA, branching=5, seed=0)
    counts = TransitionCounts(num_states, ACTIONS)
    _observed(truth, counts, np.random.default_rng(0))
    rng = np.random.default_rng(1)  # the agents' steps above, the same models
    estimate = EstimatedMDP(counts, GAMMA, smoothing=0.0)
    values = value_iteration(estimate.refresh(), tol=TOL).values
    names = ("rebuild", "refresh", "warm", "cold")
    times: dict[str, list[float]] = {name: [] for name in names}
    sweeps: list[int] = []
    for _ in range(steps):
        counts.observe(*_transition(truth, int(rng.integers(num_states * ACTIONS)), rng))
        start = time.perf_counter()
        rebuilt = counts.to_mdp(GAMMA, smoothing=0.0)
        times["rebuild"].append(time.perf_counter() - start)
        start = time.perf_counter()
        model = estimate.refresh()
        times["refresh"].append(time.perf_counter() - start)
        _check_same(rebuilt, model)
        times["cold"].append(_timed(lambda model=model: value_iteration(model, tol=TOL)))
        start = time.perf_counter()
        warm = value_iteration(model, tol=TOL, initial_values=values)
        times["warm"].append(time.perf_counter() - start)
        values = warm.values
        sweeps.append(warm.iterations)
    rebuild, refresh, warm_time, cold_time = (
        1e3 * statistics.median(times[name]) for name in names
    )
    return {
        "states": num_states,
        "rebuild ms": rebuild,
        "in-place ms": refresh,
        "rebuild / in-place": rebuild / refresh,
        "warm solve ms": warm_time,
        "warm sweeps": statistics.median(sweeps),
        "cold solve ms": cold_time,
        "re-plan ms before": rebuild + warm_time,
        "re-plan ms after": refresh + warm_time,
        "before / after": (rebuild + warm_time) / (refresh + warm_time),
    }


def _check_same(first: TabularMDP, second: TabularMDP) -> None:
    """The same model, array for array (raises if not)."""
    pairs = [(first.rewards, second.rewards), (first.terminal, second.terminal)]
    matrices = first.transition_matrix, second.transition_matrix
    if first.is_sparse:
        pairs += [(getattr(m, name) for m in matrices) for name in ("indptr", "indices", "data")]
    else:
        pairs.append(matrices)
    if not all(np.array_equal(a, b) for a, b in pairs):
        raise AssertionError("the model updated in place differs from the rebuilt one")


def _format(value: Any) -> str:
    """Three significant digits (integers as they are)."""
    if not isinstance(value, float):
        return str(value)
    rounded = float(f"{value:.3g}")
    return f"{rounded:.0f}" if abs(rounded) >= 100 else f"{value:#.3g}"


def _print(title: str, rows: list[dict[str, Any]]) -> None:
    """A table: the title, a header row, one row per size, columns right-aligned."""
    names = list(rows[0])
    cells = [[_format(row[name]) for name in names] for row in rows]
    widths = [max(len(name), *(len(row[i]) for row in cells)) for i, name in enumerate(names)]
    print(title)
    print("  ".join(name.rjust(width) for name, width in zip(names, widths, strict=True)))
    for row in cells:
        print("  ".join(cell.rjust(width) for cell, width in zip(row, widths, strict=True)))
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--workers", type=int, default=1, help="processes for the table")
    parser.add_argument("--skip-table", action="store_true", help="only the re-planning cost")
    arguments = parser.parse_args()
    sizes = (100, 1000) if arguments.quick else (100, 1000, 10_000)
    steps = 6 if arguments.quick else 40
    _print(
        "Re-planning cost per step of ModelBasedAgent (re-plan every step; value iteration, "
        "tol 1e-6, gamma 0.95): before = rebuild the estimated MDP, after = update it in place",
        [agent_replanning(size, steps) for size in sizes],
    )
    _print(
        "Where a re-plan's time goes (maximum-likelihood model; warm = from the previous values)",
        [model_replanning(size, steps) for size in sizes],
    )
    if arguments.skip_table:
        return
    if arguments.quick:
        problems = ("hallway-4", "hallway-10, step -1")
        table = sample_efficiency_table(
            seeds=2, scale=0.05, problems=problems, workers=arguments.workers
        )
    else:
        table = sample_efficiency_table(seeds=20, workers=arguments.workers)
    print(f"Sample efficiency ({table.seeds} seeds)")
    print(table.to_markdown())


if __name__ == "__main__":
    main()
