"""The runner: identical per-seed results on every backend, resume, and a SIGKILLed worker."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rlcore.experiments.experiment_file import parse_experiment
from rlcore.experiments.runner import run_experiment
from rlcore.experiments.spec import ExperimentError
from rlcore.experiments.store import ResultsStore

TINY = """
[experiment]
name = "tiny"
seed = 11
seeds = 2

[[grid]]
name = "solve"
seeds = 1
env = { id = "rlcore/Hallway-v0" }
[[grid.learner]]
name = "value-iteration"

[[grid]]
name = "hallway"
env = { id = "rlcore/Hallway-v0" }
budget = { episodes = 8 }
measure = { eval_every = 2, eval_episodes = 1, eval_max_steps = 20 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0
gamma = 0.9
epsilon = 0.5

[[grid]]
name = "lake"
env = { id = "FrozenLake-v1" }
budget = { steps = 300 }
measure = { eval_every = 100, eval_episodes = 3 }
[[grid.learner]]
name = "model-based"
planning_interval = 10

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.2, 0.5, 0.8] }
budget = { rounds = 300 }
measure = { eval_every = 50 }
[[grid.learner]]
name = "thompson"
"""

TIMING = ("rollout/episode_time", "solve/seconds")


def results(folder: Path) -> dict[str, tuple[str, dict[str, list]]]:
    """key -> (status, metric name -> rows), without the wall-clock metrics."""
    with ResultsStore(folder / "results.sqlite") as store:
        table = {}
        for run in store.runs():
            metrics = {name: store.metric_rows(run["id"], name)
                       for name in store.metric_names(run["id"]) if name not in TIMING}
            table[run["key"]] = (run["status"], metrics)
        return table


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    folder = tmp_path_factory.mktemp("serial")
    result = run_experiment(parse_experiment(TINY), folder, backend="serial", progress=False)
    assert result.complete and result.finished == 7
    return folder


def test_serial_records_every_run(serial):
    table = results(serial)
    assert all(status == "finished" for status, _ in table.values())
    _, hallway = table["hallway/rlcore-Hallway-v0/q-learning/0"]
    assert [step for step, _, _ in hallway["eval/gap"]][:1] == [0]
    expected = {"eval/greedy_return", "eval/gap", "eval/value_error", "rollout/episode_return"}
    assert expected <= set(hallway)
    _, arms = table["arms/bernoulli/thompson/1"]
    assert [step for step, _, _ in arms["bandit/regret"]] == list(range(50, 301, 50))


def test_process_backend_gives_identical_results(serial, tmp_path):
    result = run_experiment(parse_experiment(TINY), tmp_path, backend="process", workers=2,
                            progress=False)
    assert result.complete
    assert results(tmp_path) == results(serial)


def test_ray_backend_gives_identical_results(serial, tmp_path):
    ray = pytest.importorskip("ray", reason="the ray extra is not installed")
    assert not ray.is_initialized()
    result = run_experiment(parse_experiment(TINY), tmp_path, backend="ray", workers=1,
                            progress=False)
    assert result.complete
    assert not ray.is_initialized()  # the local cluster it started is shut down
    assert results(tmp_path) == results(serial)


def test_rerun_skips_finished_and_retries_failed(serial, tmp_path):
    experiment = parse_experiment(TINY)
    run_experiment(experiment, tmp_path, backend="serial", progress=False)
    with ResultsStore(tmp_path / "results.sqlite") as store:
        run = next(r for r in store.runs() if r["key"] == "lake/FrozenLake-v1/model-based/1")
        store.fail_run(run["id"], "made up")
    again = run_experiment(experiment, tmp_path, backend="serial", progress=False)
    assert (again.skipped, again.finished, again.failed) == (6, 1, 0)
    assert results(tmp_path) == results(serial)


BROKEN = TINY + """
[[grid]]
name = "broken"
env = { id = "CartPole-v1" }
[[grid.learner]]
name = "value-iteration"
"""


def test_a_failing_run_is_recorded_with_its_error_and_no_rows(tmp_path):
    # CartPole has no model to solve: the preflight refuses it; unchecked, each of its two runs
    # fails when it runs
    with pytest.raises(ExperimentError, match="no known model"):
        run_experiment(parse_experiment(BROKEN), tmp_path, backend="serial", progress=False)
    assert not (tmp_path / "results.sqlite").exists()
    result = run_experiment(parse_experiment(BROKEN), tmp_path, backend="serial", progress=False,
                            check=False)
    assert (result.failed, result.finished) == (2, 7) and not result.complete
    with ResultsStore(tmp_path / "results.sqlite") as store:
        failed = [r for r in store.runs() if r["status"] == "failed"]
        assert [store.metric_names(r["id"]) for r in failed] == [[], []]
    assert "no known model" in failed[0]["error"]
    assert not (tmp_path / "results.sqlite.holder").exists()  # the lock's holder is gone
    again = run_experiment(parse_experiment(BROKEN), tmp_path, backend="serial", progress=False,
                           check=False)
    assert (again.skipped, again.finished, again.failed) == (7, 0, 2)  # redone, failed again


KILLED = """
[experiment]
name = "killed"
seeds = 2

[[grid]]
name = "fast"
env = { id = "rlcore/Hallway-v0" }
budget = { episodes = 3 }
[[grid.learner]]
name = "q-learning"

[[grid]]
name = "slow"
env = { id = "FrozenLake-v1" }
budget = { steps = 60000 }
measure = { eval_every = 100, eval_episodes = 10 }
[[grid.learner]]
name = "q-learning"
"""

RUNNER = """
import sys
from rlcore.experiments.experiment_file import load_experiment
from rlcore.experiments.runner import run_experiment
run_experiment(load_experiment(sys.argv[1]), sys.argv[2], backend="process", workers=2,
               progress=False)
"""


def _wait_for_running_slow_run(store_path: Path, runner: subprocess.Popen, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and runner.poll() is None:
        if store_path.exists():
            try:
                with sqlite3.connect(str(store_path), timeout=5) as reader:
                    rows = reader.execute(
                        "SELECT key, status, worker FROM runs").fetchall()
            except sqlite3.OperationalError:  # the schema is being created
                rows = []
            fast_done = [k for k, s, _ in rows if k.startswith("fast/") and s == "finished"]
            slow = [w for k, s, w in rows if k.startswith("slow/") and s == "running"]
            if len(fast_done) == 2 and slow:
                return int(slow[0])
        time.sleep(0.02)
    raise AssertionError("no slow run was seen running")


def test_a_sigkilled_worker_is_marked_failed_and_redone(tmp_path):
    path = tmp_path / "killed.toml"
    path.write_text(KILLED)
    folder = tmp_path / "run"
    runner = subprocess.Popen([sys.executable, "-c", RUNNER, str(path), str(folder)])
    try:
        worker = _wait_for_running_slow_run(folder / "results.sqlite", runner, timeout=60)
        os.kill(worker, signal.SIGKILL)
        assert runner.wait(timeout=60) == 0
    finally:
        if runner.poll() is None:
            runner.kill()
    store_path = folder / "results.sqlite"
    with sqlite3.connect(str(store_path)) as reader:
        assert reader.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        statuses = dict(reader.execute("SELECT key, status FROM runs").fetchall())
    assert statuses["fast/rlcore-Hallway-v0/q-learning/0"] == "finished"
    assert statuses["fast/rlcore-Hallway-v0/q-learning/1"] == "finished"
    assert "failed" in {statuses[k] for k in statuses if k.startswith("slow/")}
    assert "running" not in statuses.values()
    before = results(folder)
    again = run_experiment(parse_experiment(KILLED), folder, backend="process", workers=2,
                           progress=False)
    assert again.complete and again.skipped >= 2
    after = results(folder)
    for key in ("fast/rlcore-Hallway-v0/q-learning/0", "fast/rlcore-Hallway-v0/q-learning/1"):
        assert after[key] == before[key]  # no finished run lost or changed
    reference = tmp_path / "reference"
    run_experiment(parse_experiment(KILLED), reference, backend="serial", progress=False)
    assert after == results(reference)  # the redone runs equal runs never killed


INTERRUPTED = KILLED.replace("steps = 60000", "steps = 120000").replace(
    "eval_every = 100", "eval_every = 200"
)

INTERRUPTED_RUNNER = """
import signal
import sys
# A shell that starts a job in the background sets SIGINT to "ignore" for it, and Python
# keeps an ignored SIGINT; restore Ctrl-C's usual KeyboardInterrupt for this runner.
signal.signal(signal.SIGINT, signal.default_int_handler)
from rlcore.experiments.experiment_file import load_experiment
from rlcore.experiments.runner import run_experiment
result = run_experiment(load_experiment(sys.argv[1]), sys.argv[2], backend=sys.argv[3],
                        workers=2, progress=False)
print("interrupted" if result.interrupted else "complete")
"""


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_ctrl_c_keeps_finished_runs_and_resume_completes(tmp_path, backend):
    path = tmp_path / "killed.toml"
    path.write_text(INTERRUPTED)
    folder = tmp_path / "run"
    runner = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED_RUNNER, str(path), str(folder), backend],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        _wait_for_running_slow_run(folder / "results.sqlite", runner, timeout=60)
        os.killpg(runner.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        output, errors = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    last_line = output.strip().splitlines()[-1] if output.strip() else ""
    assert (runner.returncode, last_line) == (0, "interrupted"), (output, errors)
    with sqlite3.connect(str(folder / "results.sqlite")) as reader:
        assert reader.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        statuses = dict(reader.execute("SELECT key, status FROM runs").fetchall())
    assert statuses["fast/rlcore-Hallway-v0/q-learning/0"] == "finished"
    assert statuses["fast/rlcore-Hallway-v0/q-learning/1"] == "finished"
    assert "running" not in statuses.values()
    before = results(folder)
    again = run_experiment(parse_experiment(INTERRUPTED), folder, backend="serial", progress=False)
    assert again.complete and again.skipped >= 2
    after = results(folder)
    for key in ("fast/rlcore-Hallway-v0/q-learning/0", "fast/rlcore-Hallway-v0/q-learning/1"):
        assert after[key] == before[key]
    reference = tmp_path / "reference"
    run_experiment(parse_experiment(INTERRUPTED), reference, backend="serial", progress=False)
    assert after == results(reference)
