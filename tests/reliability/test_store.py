"""The results store is a faithful record: a killed runner, a second runner, an edited file,
a corrupt store and a stale attempt never leave it wrong.

The record compared is every run's metric rows (every name, step, episode, value), without
the wall-clock metrics, against an uninterrupted run of the same experiment.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rlcore.experiments.experiment_file import parse_experiment
from rlcore.experiments.runner import HOLDER_NAME, run_experiment
from rlcore.experiments.store import (
    ResultsStore,
    StaleAttemptError,
    StoreError,
    StoreLockedError,
    StoreMismatchError,
)

# Nine runs: three quick ones (a kill may land mid-commit), then runs of about a second
# (more on the process backend), longer than the kills' delays, so three kills leave work.
EXPERIMENT = """
[experiment]
name = "faithful"
seed = 5
seeds = 3

[[grid]]
name = "hall"
env = { id = "rlcore/Hallway-v0" }
budget = { episodes = 2000 }
measure = { eval_every = 100, eval_episodes = 2, eval_max_steps = 30 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0
epsilon = 0.2

[[grid]]
name = "lake"
env = { id = "FrozenLake-v1" }
budget = { steps = 100000 }
measure = { eval_every = 4000, eval_episodes = 10 }
[[grid.learner]]
name = "q-learning"
epsilon = 0.2

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.2, 0.5, 0.8] }
budget = { rounds = 100000 }
measure = { eval_every = 5000 }
[[grid.learner]]
name = "thompson"
"""

RUNNER = """
import sys
from rlcore.experiments.experiment_file import load_experiment
from rlcore.experiments.runner import run_experiment
run_experiment(load_experiment(sys.argv[1]), sys.argv[2], backend="process", workers=2,
               progress=False)
"""

TIMING = ("rollout/episode_time", "solve/seconds")
HAS_PROC = Path("/proc/self/stat").exists()


def record(folder: Path) -> dict[str, tuple[str, dict[str, list]]]:
    """key -> (status, metric name -> rows), without the wall-clock metrics."""
    with ResultsStore(folder / "results.sqlite") as store:
        return {
            run["key"]: (
                run["status"],
                {
                    name: store.metric_rows(run["id"], name)
                    for name in store.metric_names(run["id"])
                    if name not in TIMING
                },
            )
            for run in store.runs()
        }


def staged_rows(folder: Path) -> int:
    with sqlite3.connect(str(folder / "results.sqlite")) as reader:
        assert reader.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return int(reader.execute("SELECT COUNT(*) FROM staged_metrics").fetchone()[0])


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, dict]:
    """The experiment run once, uninterrupted (serial: the backends agree run for run)."""
    folder = tmp_path_factory.mktemp("reference")
    result = run_experiment(parse_experiment(EXPERIMENT), folder, backend="serial",
                            progress=False)
    assert result.complete and result.finished == 9
    return folder, record(folder)


def start_runner(tmp_path: Path, folder: Path) -> subprocess.Popen:
    """The experiment on the process backend (2 workers) in a child; its stderr to a file."""
    path = tmp_path / "faithful.toml"
    path.write_text(EXPERIMENT)
    with open(tmp_path / "runner.stderr", "ab") as errors:
        return subprocess.Popen([sys.executable, "-c", RUNNER, str(path), str(folder)],
                                stdout=subprocess.DEVNULL, stderr=errors)


def wait_for_a_running_run(folder: Path, runner: subprocess.Popen, timeout: float = 60) -> None:
    """Until a worker of ``runner`` (not of a runner killed before) has started a run, or
    ``runner`` has ended."""
    since, deadline = time.time(), time.monotonic() + timeout
    while runner.poll() is None:
        assert time.monotonic() < deadline, "no run was seen running"
        try:
            with sqlite3.connect(str(folder / "results.sqlite"), timeout=5) as reader:
                if reader.execute(
                    "SELECT 1 FROM runs WHERE status = 'running' AND started > ?", (since,)
                ).fetchone():
                    return
        except sqlite3.Error:  # not created yet
            pass
        time.sleep(0.02)


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text.rsplit(")", 1)[1].split()  # [state, ppid, ...] after "pid (name)"


def children_of(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := _stat(int(entry.name))) and int(fields[1]) == pid:
            found.add(int(entry.name))
    return found


def alive(pid: int) -> bool:
    fields = _stat(pid)
    return fields is not None and fields[0] not in ("Z", "X")  # a zombie has ended


def sigkill_runner(runner: subprocess.Popen) -> dict[int, bytes]:
    """SIGKILL the runner; return its children (pid -> command line), listed while stopped."""
    os.kill(runner.pid, signal.SIGSTOP)  # no worker can start between listing and the kill
    children = {}
    for pid in children_of(runner.pid):
        try:
            children[pid] = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:  # it ended meanwhile
            pass
    os.kill(runner.pid, signal.SIGKILL)
    runner.wait(timeout=10)
    return children


def assert_all_end(pids: set[int], within: float = 5.0) -> None:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline and any(alive(pid) for pid in pids):
        time.sleep(0.05)
    assert not [pid for pid in pids if alive(pid)], "workers outlived their runner"


@pytest.mark.skipif(not HAS_PROC, reason="finds the runner's workers through /proc")
@pytest.mark.parametrize(
    ("seed", "times"), [(20240611, 3), pytest.param(97, 8, marks=pytest.mark.slow)]
)
def test_sigkilled_runner_resumed_equals_an_uninterrupted_run(tmp_path, reference, seed, times):
    folder = tmp_path / "run"
    delays, kills = random.Random(seed), 0
    for _ in range(times):
        runner = start_runner(tmp_path, folder)
        try:
            wait_for_a_running_run(folder, runner)
            time.sleep(delays.uniform(0.0, 1.0 if times <= 3 else 0.4))
            if runner.poll() is not None:  # finished before the kill: nothing to kill
                break
            children = sigkill_runner(runner)
            kills += 1
        finally:
            if runner.poll() is None:
                runner.kill()
        workers = [pid for pid, command in children.items() if b"spawn_main" in command]
        assert workers, "the runner had no worker to orphan"
        assert_all_end(set(children))  # the workers and multiprocessing's resource tracker
    assert kills >= 2  # three here; a much faster machine may finish a cycle before its kill
    result = run_experiment(parse_experiment(EXPERIMENT), folder, backend="process",
                            workers=2, progress=False)
    assert result.complete
    assert record(folder) == reference[1]  # nothing duplicated, nothing lost, nothing stale
    assert staged_rows(folder) == 0
    assert not (folder / HOLDER_NAME).exists()


def test_a_second_runner_is_refused_naming_the_holder(tmp_path, reference):
    folder = tmp_path / "run"
    first = start_runner(tmp_path, folder)
    try:
        wait_for_a_running_run(folder, first)
        assert first.poll() is None
        with pytest.raises(StoreLockedError) as refused:
            run_experiment(parse_experiment(EXPERIMENT), folder, backend="serial",
                           progress=False)
        assert first.wait(timeout=60) == 0, (tmp_path / "runner.stderr").read_text()
    finally:
        if first.poll() is None:
            first.kill()
    message = str(refused.value)
    assert "\n" not in message and str(folder) in message
    assert f"pid {first.pid}" in message and socket.gethostname() in message
    assert "since" in message
    assert record(folder) == reference[1]
    again = run_experiment(parse_experiment(EXPERIMENT), folder, backend="serial",
                           progress=False)
    assert (again.skipped, again.finished) == (9, 0)  # the lock was released


@pytest.mark.parametrize(
    ("old", "new", "change"),
    [
        ("epsilon = 0.2", "epsilon = 0.9", "epsilon 0.2 -> 0.9"),
        ("steps = 100000", "steps = 90000", "budget steps 100000 -> 90000"),
        ("seed = 5", "seed = 6", "root seed 5 -> 6"),
        ("eval_every = 4000", "eval_every = 8000", "measure eval_every 4000 -> 8000"),
    ],
)
def test_an_edited_experiment_is_refused_and_the_record_kept(tmp_path, reference, old, new,
                                                             change):
    folder = tmp_path / "run"
    shutil.copytree(reference[0], folder)
    edited = parse_experiment(EXPERIMENT.replace(old, new))
    with pytest.raises(StoreMismatchError) as refused:
        run_experiment(edited, folder, backend="serial", progress=False)
    message = str(refused.value)
    assert "\n" not in message and str(folder) in message and change in message
    assert "--out" in message
    assert record(folder) == reference[1]
    again = run_experiment(parse_experiment(EXPERIMENT), folder, backend="serial",
                           progress=False)
    assert (again.skipped, again.finished) == (9, 0)  # unchanged: resumed as before


def test_another_experiment_or_other_runs_are_refused(tmp_path, reference):
    folder = tmp_path / "run"
    shutil.copytree(reference[0], folder)
    renamed = parse_experiment(EXPERIMENT.replace('name = "faithful"', 'name = "other"'))
    with pytest.raises(StoreMismatchError, match="holds experiment 'faithful', not 'other'"):
        run_experiment(renamed, folder, backend="serial", progress=False)
    more_seeds = parse_experiment(EXPERIMENT.replace("seeds = 3", "seeds = 4"))
    with pytest.raises(StoreMismatchError, match="hall/rlcore-Hallway-v0/q-learning/3' is new"):
        run_experiment(more_seeds, folder, backend="serial", progress=False)
    fewer_seeds = parse_experiment(EXPERIMENT.replace("seeds = 3", "seeds = 2"))
    with pytest.raises(StoreMismatchError, match="q-learning/2' is no longer in the experiment"):
        run_experiment(fewer_seeds, folder, backend="serial", progress=False)
    assert record(folder) == reference[1]


def _foreign_database(path: Path) -> None:
    with sqlite3.connect(str(path)) as foreign:
        foreign.execute("CREATE TABLE things (id INTEGER PRIMARY KEY, name TEXT)")
        foreign.execute("INSERT INTO things (name) VALUES ('mine')")


def _old_rlcore_store(path: Path) -> None:
    with sqlite3.connect(str(path)) as old:
        for table in ("experiments", "runs", "metrics"):
            old.execute(f"CREATE TABLE {table} (id INTEGER)")


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        ("truncated", "damaged"),
        ("random bytes", "is not an rlcore results store (file is not a database)"),
        ("foreign", "is not an rlcore results store (no rlcore_store table)"),
        ("old rlcore", "is not an rlcore results store (from an rlcore before store format 1)"),
    ],
)
def test_a_corrupt_or_foreign_store_is_refused_naming_the_file(tmp_path, reference, damage,
                                                               reason):
    folder = tmp_path / "run"
    folder.mkdir()
    path = folder / "results.sqlite"
    if damage == "truncated":
        whole = (reference[0] / "results.sqlite").read_bytes()
        path.write_bytes(whole[: len(whole) // 2])
    elif damage == "random bytes":
        path.write_bytes(random.Random(7).randbytes(8192))
    elif damage == "foreign":
        _foreign_database(path)
    else:
        _old_rlcore_store(path)
    before = path.read_bytes()
    for attempt in (lambda: ResultsStore(path),
                    lambda: run_experiment(parse_experiment(EXPERIMENT), folder,
                                           backend="serial", progress=False)):
        with pytest.raises(StoreError) as refused:
            attempt()
        message = str(refused.value)
        assert message.startswith(str(path)) and "\n" not in message
        assert reason in message, message
        assert not isinstance(refused.value, sqlite3.Error)
    assert path.read_bytes() == before  # refused before anything was written


def test_a_database_error_after_opening_names_the_file(tmp_path):
    path = tmp_path / "results.sqlite"
    store = ResultsStore(path)
    with sqlite3.connect(str(path)) as other:
        other.execute("DROP TABLE metrics")
    with pytest.raises(StoreError, match=f"^{path}: no such table: metrics$"):
        store.metric_rows(1, "eval/gap")
    store.close()


def test_a_stale_attempt_writes_nothing(tmp_path):
    store = ResultsStore(tmp_path / "results.sqlite")
    experiment = store.add_experiment("demo", "")
    run = store.add_runs(experiment, [("r/0", "q-learning", "hallway", 0, "{}")])["r/0"]
    first = store.reset_run(run)
    orphan = store.writer(run, attempt=first, batch_size=2)
    orphan.log("x", 1.0, step=1)
    orphan.log("x", 2.0, step=2)  # staged
    orphan.log("x", 3.0, step=3)
    # Its runner was killed; the next runner redoes the run in a new attempt.
    second = store.reset_run(run)
    assert second == first + 1
    with pytest.raises(StaleAttemptError):
        orphan.finish({"values": [666.0]})  # the run is pending in another attempt
    with pytest.raises(StaleAttemptError):
        store.start_run(run, first)  # nor can a stale task start it
    with store.writer(run, attempt=second) as fresh:
        fresh.log("x", 10.0, step=1)
        with pytest.raises(StaleAttemptError):
            orphan.log("x", 4.0, step=4)  # a full batch: fenced out while the run is running
        with pytest.raises(StaleAttemptError, match="attempt 1 is stale"):
            orphan.finish({"values": [666.0]})
        fresh.finish({"values": [1.0]})
    with pytest.raises(StaleAttemptError):
        orphan.finish({"values": [666.0]})  # nor once it is finished
    orphan.fail("the orphan's error")  # fenced too: changes nothing
    (row,) = store.runs()
    assert (row["status"], row["attempts"], row["error"]) == ("finished", second, None)
    assert row["result"] == {"values": [1.0]}
    assert store.metric_rows(run, "x") == [(1, None, 10.0)]
    assert store.connection.execute("SELECT COUNT(*) FROM staged_metrics").fetchone()[0] == 0
    store.close()
