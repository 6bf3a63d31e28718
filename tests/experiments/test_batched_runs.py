"""The runner's batches: a cell's seeds stepped together give each run its rows alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rlcore.experiments import ResultsStore, run_experiment
from rlcore.experiments import runs as runs_module
from rlcore.experiments.experiment_file import parse_experiment
from rlcore.experiments.runner import _jobs
from rlcore.experiments.runs import EPISODE_TIME, batchable
from rlcore.experiments.spec import ExperimentError, RunSpec, expand_runs

TOML = """
[experiment]
name = "batched"
seed = 3
seeds = 5

[[grid]]
name = "lake"
env = [{ id = "FrozenLake-v1", label = "lake" },
       { id = "rlcore/Hallway-v0", label = "hallway" }]
budget = { steps = 2500 }
measure = { eval_every = 700, eval_episodes = 3, eval_max_steps = 60, epsilon = 0.05 }
[[grid.learner]]
name = "q-learning"
epsilon = 0.3
[[grid.learner]]
name = "sarsa"
learning_rate = 0.5
[[grid.learner]]
name = "model-based"

[[grid]]
name = "episodes"
env = { id = "rlcore/Hallway-v0", label = "hallway" }
budget = { episodes = 20 }
measure = { eval_every = 5, eval_episodes = 1 }
[[grid.learner]]
name = "expected-sarsa"
"""


def experiment(text: str = TOML) -> Any:
    return parse_experiment(text)


def record(folder: Path) -> dict[str, Any]:
    """Every run's status, result and rows by name (wall-clock times left out)."""
    with ResultsStore(folder / "results.sqlite") as store:
        runs = {}
        for run in store.runs():
            rows = {name: store.metric_rows(run["id"], name)
                    for name in store.metric_names(run["id"]) if name != EPISODE_TIME}  # fmt: skip
            times = store.metric_rows(run["id"], EPISODE_TIME)
            rows["episode steps"] = [(step, episode) for step, episode, _ in times]
            runs[run["key"]] = (run["status"], json.dumps(run["result"], sort_keys=True), rows)
        return runs


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_each_batched_run_equals_the_run_alone(tmp_path: Path, backend: str) -> None:
    batched = run_experiment(experiment(), tmp_path / "batched", backend=backend,
                             workers=2, progress=False)  # fmt: skip
    alone = run_experiment(experiment(), tmp_path / "alone", backend="serial", progress=False,
                           batch=False)  # fmt: skip
    assert batched.complete and alone.complete and batched.total == 35
    first, second = record(tmp_path / "batched"), record(tmp_path / "alone")
    assert first.keys() == second.keys()
    for key in first:
        assert first[key] == second[key], key
    some = first["lake/lake/q-learning/0"][2]
    assert len(some["eval/gap"]) == 5  # 0, 700, 1400, 2100 and the end, 2500
    assert len(some["eval/greedy_return"]) == 5 and some["rollout/episode_return"]


def test_only_tabular_step_budgets_batch_and_a_cell_splits_over_the_workers() -> None:
    specs = expand_runs(experiment())
    kinds = {(spec.grid, spec.learner): batchable(spec) for spec in specs}
    assert kinds == {("lake", "q-learning"): True, ("lake", "sarsa"): True,
                     ("lake", "model-based"): False,
                     ("episodes", "expected-sarsa"): False}  # fmt: skip
    from rlcore.experiments.runner import Task

    tasks = [Task("s", index, spec.to_json(), 1) for index, spec in enumerate(specs)]
    jobs = _jobs(tasks, workers=2)
    batches = [job for job in jobs if len(job) > 1]
    assert sorted(len(job) for job in batches) == [2, 2, 2, 2, 3, 3, 3, 3]  # 4 cells of 5
    for job in batches:  # one cell each, seeds in order
        cells = {json.dumps({k: v for k, v in json.loads(t.spec).items()
                             if k not in ("key", "seed", "seed_index")}) for t in job}  # fmt: skip
        assert len(cells) == 1
        indices = [RunSpec.from_json(t.spec).seed_index for t in job]
        assert indices == sorted(indices)
    assert sum(len(job) for job in jobs) == len(tasks) == 35


def test_a_failed_batch_fails_all_its_runs_and_is_redone_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = TOML.split("[[grid.learner]]\nname = \"sarsa\"")[0]  # the q-learning cells only
    original = runs_module._learn_batch
    calls = []

    def failing(*args: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("out of luck")
        return original(*args)

    monkeypatch.setattr(runs_module, "_learn_batch", failing)
    first = run_experiment(experiment(text), tmp_path / "out", backend="serial", progress=False)
    assert first.failed == 5 and first.finished == 5  # one cell failed whole, the other not
    with ResultsStore(tmp_path / "out" / "results.sqlite") as store:
        failed = [run for run in store.runs() if run["status"] == "failed"]
        assert {run["error"] for run in failed} == {"RuntimeError: out of luck"}
        assert all(not store.metric_names(run["id"]) for run in failed)
    again = run_experiment(experiment(text), tmp_path / "out", backend="serial", progress=False)
    assert again.finished == 5 and again.skipped == 5 and again.complete
    alone = run_experiment(experiment(text), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert alone.complete
    assert record(tmp_path / "out") == record(tmp_path / "alone")


def test_a_stale_attempt_in_a_batch_writes_nothing_for_that_run(tmp_path: Path) -> None:
    text = TOML.split("[[grid.learner]]\nname = \"sarsa\"")[0].replace("seeds = 5", "seeds = 2")
    both = ('env = [{ id = "FrozenLake-v1", label = "lake" },\n'
            '       { id = "rlcore/Hallway-v0", label = "hallway" }]')
    text = text.replace(both, 'env = { id = "FrozenLake-v1", label = "lake" }')
    spec = experiment(text)
    store = ResultsStore(tmp_path / "results.sqlite")
    experiment_id = store.add_experiment(spec.name, text)
    specs = expand_runs(spec)
    ids = store.add_runs(experiment_id, [(s.key, s.learner, s.env.label, s.seed, s.to_json())
                                         for s in specs])  # fmt: skip
    attempts = store.reset_runs(ids.values())
    jobs = [(ids[s.key], s.to_json(), attempts[ids[s.key]]) for s in specs]
    jobs[1] = (jobs[1][0], jobs[1][1], jobs[1][2] - 1)  # an attempt since redone
    statuses = runs_module.execute_batch(str(store.path), jobs)
    assert statuses == ["finished", "stale"]
    runs = {run["key"]: run for run in store.runs()}
    assert runs[specs[0].key]["status"] == "finished"
    assert runs[specs[1].key]["status"] == "pending"
    assert not store.metric_names(ids[specs[1].key])
    store.close()


def test_a_thousand_seeds_are_an_ordinary_experiment(tmp_path: Path) -> None:
    text = """
[experiment]
name = "many"
seeds = 1000
[[grid]]
name = "lake"
env = { id = "FrozenLake-v1", label = "lake" }
budget = { steps = 300 }
measure = { eval_every = 100, eval_episodes = 0 }
[[grid.learner]]
name = "q-learning"
"""
    result = run_experiment(experiment(text), tmp_path / "many", backend="serial", progress=False)
    assert result.complete and result.total == 1000
    with ResultsStore(tmp_path / "many" / "results.sqlite") as store:
        run = store.runs()[-1]
        gaps = store.metric_rows(run["id"], "eval/gap")
        assert [step for step, _, _ in gaps] == [0, 100, 200, 300]
        assert np.isfinite([value for _, _, value in gaps]).all()


DQN_TOML = """
[experiment]
name = "dqn-batched"
seed = 1
seeds = 3

[[grid]]
name = "pole"
env = { id = "CartPole-v1", label = "pole" }
budget = { steps = 400 }
measure = { eval_every = 150, eval_episodes = 2, eval_max_steps = 50 }
[[grid.learner]]
name = "dqn"
learning_starts = 60
train_freq = 16
gradient_steps = 4
batch_size = 16
target_update_interval = 32
buffer_size = 300
net_arch = [16]
"""


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_each_batched_dqn_run_equals_the_run_alone(tmp_path: Path, backend: str) -> None:
    pytest.importorskip("torch")
    specs = expand_runs(experiment(DQN_TOML))
    assert all(batchable(spec) for spec in specs)
    batched = run_experiment(experiment(DQN_TOML), tmp_path / "batched", backend=backend,
                             workers=2, progress=False)  # fmt: skip
    alone = run_experiment(experiment(DQN_TOML), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert batched.complete and alone.complete and batched.total == 3
    first, second = record(tmp_path / "batched"), record(tmp_path / "alone")
    assert first == second
    rows = first["pole/pole/dqn/0"][2]
    assert [step for step, _, _ in rows["eval/greedy_return"]] == [0, 150, 300, 400]
    assert rows["rollout/episode_return"]


def test_dqn_cells_batcheddqn_cannot_take_run_seed_by_seed(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    text = DQN_TOML.replace('name = "dqn"\n', 'name = "dqn"\narchitecture = "per_action"\n')
    assert not any(batchable(spec) for spec in expand_runs(experiment(text)))
    lake = DQN_TOML.replace('"CartPole-v1"', '"FrozenLake-v1"').replace("seeds = 3", "seeds = 2")
    assert all(batchable(spec) for spec in expand_runs(experiment(lake)))  # known once made
    result = run_experiment(experiment(lake), tmp_path / "lake", backend="serial",
                            progress=False)  # fmt: skip
    alone = run_experiment(experiment(lake), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert result.complete and alone.complete
    assert record(tmp_path / "lake") == record(tmp_path / "alone")


def test_each_batched_reinforce_run_equals_the_run_alone(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    text = (DQN_TOML.replace("dqn-batched", "reinforce-batched")
            .split("[[grid.learner]]")[0] + '[[grid.learner]]\nname = "reinforce"\n')  # fmt: skip
    assert all(batchable(spec) for spec in expand_runs(experiment(text)))
    batched = run_experiment(experiment(text), tmp_path / "batched", backend="process",
                             workers=2, progress=False)  # fmt: skip
    alone = run_experiment(experiment(text), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert batched.complete and alone.complete
    assert record(tmp_path / "batched") == record(tmp_path / "alone")
    linear = text.replace('name = "reinforce"\n', 'name = "reinforce"\npolicy = "linear_softmax"\n')
    assert not any(batchable(spec) for spec in expand_runs(experiment(linear)))


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_dqn_seeds_on_vector_envs_batch_and_equal_the_runs_alone(
    tmp_path: Path, backend: str
) -> None:
    pytest.importorskip("torch")
    text = DQN_TOML.replace('label = "pole"', 'num_envs = 3, label = "pole"')
    specs = expand_runs(experiment(text))
    assert all(spec.env.num_envs == 3 and batchable(spec) for spec in specs)
    batched = run_experiment(experiment(text), tmp_path / "batched", backend=backend,
                             workers=2, progress=False)  # fmt: skip
    alone = run_experiment(experiment(text), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert batched.complete and alone.complete
    first = record(tmp_path / "batched")
    assert first == record(tmp_path / "alone")
    rows = first["pole/pole/dqn/0"][2]
    # vector steps of 3 env steps: the points at 150 and 300 fall on one; the budget of 400
    # ends at the first vector step past it (SB3's rule), 402, measured there
    assert [step for step, _, _ in rows["eval/greedy_return"]] == [0, 150, 300, 402]
    one_env = record_of(tmp_path, DQN_TOML)
    assert rows["rollout/episode_return"] != one_env["pole/pole/dqn/0"][2]["rollout/episode_return"]


def record_of(tmp_path: Path, text: str) -> dict[str, Any]:
    run_experiment(experiment(text), tmp_path / "other", backend="serial", progress=False)
    return record(tmp_path / "other")


def test_reinforce_seeds_on_vector_envs_batch_and_q_learning_refuses_one(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    text = (DQN_TOML.replace('label = "pole"', 'num_envs = 2, label = "pole"')
            .split("[[grid.learner]]")[0] + '[[grid.learner]]\nname = "reinforce"\n')  # fmt: skip
    assert all(batchable(spec) for spec in expand_runs(experiment(text)))
    batched = run_experiment(experiment(text), tmp_path / "batched", backend="process",
                             workers=2, progress=False)  # fmt: skip
    alone = run_experiment(experiment(text), tmp_path / "alone", backend="serial",
                           progress=False, batch=False)  # fmt: skip
    assert batched.complete and batched.total == 3 and alone.complete
    assert record(tmp_path / "batched") == record(tmp_path / "alone")
    lake = text.replace('"CartPole-v1"', '"FrozenLake-v1"').replace('"reinforce"', '"q-learning"')
    with pytest.raises(ExperimentError, match=(
        r"learner 'q-learning' on env 'pole': q-learning learns from one env, not a vector env "
        r"of num_envs=2 \(learners that take num_envs: dqn, reinforce\)"
    )):
        run_experiment(experiment(lake), tmp_path / "lake", backend="serial", progress=False)
