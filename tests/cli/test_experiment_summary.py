"""``rlcore experiment`` ends with the table of each row's final figures, read from the store."""

from __future__ import annotations

import re

import numpy as np
from click.testing import CliRunner

from rlcore.bandits import lai_robbins_bound
from rlcore.cli import main
from rlcore.cli.intervals import bootstrap_estimate, estimate_text
from rlcore.cli.summary import WIDTH
from rlcore.experiments.runs import GREEDY_RETURN
from rlcore.experiments.store import ResultsStore

TINY = """
[experiment]
name = "summary"
seeds = 3

[[grid]]
name = "exact"
seeds = 1
env = [{ id = "rlcore/Hallway-v0", label = "hallway" }, { id = "FrozenLake-v1", label = "lake" }]
[[grid.learner]]
name = "value-iteration"

[[grid]]
name = "walk"
env = { id = "rlcore/Hallway-v0", label = "hallway" }
budget = { episodes = 30 }
measure = { eval_every = 1, eval_episodes = 1, epsilon = 1e-6, success_return = 1000.0 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0
gamma = 0.9
epsilon = 0.5

[[grid]]
name = "sweep"
seeds = 2
env = { id = "rlcore/Hallway-v0", label = "hallway" }
budget = { episodes = 10 }
measure = { eval_every = 5, eval_episodes = 1, epsilon = 1e-6, success_return = 1000.0 }
[[grid.learner]]
name = "q-learning"
learning_rate = [0.5, 1.0]
epsilon = [0.25, 0.5]
gamma = 0.9

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.1, 0.9], label = "two" }
budget = { rounds = 300 }
measure = { eval_every = 100 }
[[grid.learner]]
name = "ucb1"
[[grid.learner]]
name = "thompson"
"""


def _run(tmp_path):
    path = tmp_path / "summary.toml"
    path.write_text(TINY)
    out = tmp_path / "run"
    result = CliRunner().invoke(
        main, ["experiment", str(path), "--out", str(out), "--backend", "serial",
               "--no-progress", "--no-report"],
    )
    assert result.exit_code == 0, result.output
    return result.output, out / "results.sqlite"


def _row(lines, first_words):
    """The table line whose first cells are ``first_words``, split on runs of 2+ spaces."""
    for line in lines:
        cells = re.split(r"\s{2,}", line.strip())
        if cells[: len(first_words)] == first_words:
            return cells
    raise AssertionError(f"no row {first_words} in:\n" + "\n".join(lines))


def test_experiment_ends_with_the_table_of_final_figures(tmp_path):
    output, store_path = _run(tmp_path)
    lines = output.splitlines()
    table = lines[lines.index("final figures (mean over the finished seeds):"):]
    assert all(len(line) <= WIDTH for line in table), max(table, key=len)
    # exact solutions: V*(s0) = 729 for the hallway at gamma 0.9 (0.9^3 * 1000), 0.542 FrozenLake
    assert _row(table, ["hallway", "value-iteration"])[2:4] == ["0.9", "729"]
    assert _row(table, ["lake", "value-iteration"])[2:4] == ["0.99", "0.542"]
    heading = "walk: rlcore/Hallway-v0, 30 episodes; mean [95% bootstrap interval over 3 seeds]"
    assert heading in table
    with ResultsStore(store_path) as store:
        runs = {run["key"]: run for run in store.runs()}
        walks = [runs[f"walk/hallway/q-learning/{i}"]["id"] for i in range(3)]
        finals = [store.metric_rows(run, GREEDY_RETURN)[-1][2] for run in walks]
        regrets = [runs[f"arms/two/thompson/{i}"]["result"]["final_regret"] for i in range(3)]
    walk = _row(table, ["q-learning"])
    assert walk[1] == "0.9" and walk[2] == estimate_text(bootstrap_estimate(finals))
    assert walk[4] == "729"  # V*(s0) beside V^pi(s0), both discounted
    assert walk[5].endswith("/3")  # seeds that reached epsilon-optimal
    thompson = _row(table, ["thompson"])
    assert thompson[1] == estimate_text(bootstrap_estimate(regrets))
    bound = lai_robbins_bound([0.1, 0.9], 300)
    assert thompson[2] == f"{bound:.3g}" and thompson[3] == f"{np.mean(regrets) / bound:.3g}"
    # labels too long for one line of 100 columns get a line of their own above their figures
    label = table.index("  q-learning[learning_rate=0.5,epsilon=0.25]")
    assert table[label - 2] == "  learner" and table[label - 1].startswith("    gamma  return")
    assert table[label + 1].startswith("    0.9    ")
    assert any("asymptotic lower bound" in line for line in table)
    assert any("undiscounted" in line for line in table)


def test_intervals_stay_inside_the_range_of_the_values():
    returns = [0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0]  # FrozenLake: in [0, 1]
    estimate = bootstrap_estimate(returns)
    assert 0.0 <= estimate.low <= estimate.mean <= estimate.high <= 1.0
    assert estimate.mean == 0.7 and estimate.count == 10
    assert bootstrap_estimate(returns) == estimate  # a fixed generator: the same interval
    assert bootstrap_estimate([np.nan, 2.0]).count == 1
