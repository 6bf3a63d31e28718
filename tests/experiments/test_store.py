"""The SQLite results store: WAL, staged batches committed with the status, failures, exports."""

from __future__ import annotations

import csv
import importlib.util
import json
import sqlite3

import numpy as np
import pytest

from rlcore.experiments.store import (
    ResultsStore,
    export_tensorboard,
    identity_hash,
    package_versions,
)


def _store(tmp_path, runs=1):
    store = ResultsStore(tmp_path / "results.sqlite")
    experiment = store.add_experiment("demo", "[[grid]]")
    rows = [(f"r/{i}", "q-learning", "hallway", i, json.dumps({"i": i})) for i in range(runs)]
    return store, experiment, store.add_runs(experiment, rows)


def test_wal_mode_tables_and_versions(tmp_path):
    store, experiment, ids = _store(tmp_path)
    assert store.connection.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    tables = {row[0] for row in store.connection.execute("SELECT name FROM sqlite_master")}
    assert {"rlcore_store", "experiments", "runs", "metrics", "series", "staged_metrics"} <= tables
    marker = store.connection.execute("SELECT format, version FROM rlcore_store").fetchall()
    assert marker == [("rlcore-results", 2)]
    assert store.add_experiment("demo", "other") == experiment  # the same experiment again
    with store.writer(ids["r/0"]) as writer:
        writer.log("x", 1.0, step=1)
    (run,) = store.runs()
    assert run["status"] == "finished" and run["wall_time"] >= 0
    assert run["versions"]["numpy"] and run["versions"]["gymnasium"]
    assert set(package_versions()) >= {"rlcore", "numpy", "gymnasium", "torch"}
    store.close()
    with ResultsStore(tmp_path / "results.sqlite") as reopened:  # an rlcore store: accepted
        assert reopened.statuses(experiment) == {"r/0": "finished"}


def test_rows_are_staged_in_batches_and_committed_with_the_status(tmp_path):
    store, _, ids = _store(tmp_path)
    reader = sqlite3.connect(str(store.path))

    def counts():
        return tuple(reader.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
                     for table in ("metrics", "staged_metrics"))

    writer = store.writer(ids["r/0"], batch_size=3)
    writer.log("x", 1.0, step=1)
    writer.log("x", 2.0, step=2)
    assert counts() == (0, 0)
    writer.log("x", 3.0, step=3)  # the batch is full: staged in one transaction
    assert counts() == (0, 3)
    writer.log("x", 4.0, step=4)
    assert store.status(ids["r/0"]) == "running"
    assert store.metric_rows(ids["r/0"], "x") == []  # nothing of a running run is visible
    writer.finish({"values": [1.0]})  # the rows and the status, in one transaction
    assert counts() == (4, 0)
    assert store.status(ids["r/0"]) == "finished"
    assert store.runs()[0]["result"] == {"values": [1.0]}
    assert [value for _, _, value in store.metric_rows(ids["r/0"], "x")] == [1.0, 2.0, 3.0, 4.0]


def test_an_exception_marks_the_run_failed_and_drops_its_rows(tmp_path):
    store, _, ids = _store(tmp_path)
    with pytest.raises(RuntimeError), store.writer(ids["r/0"], batch_size=1) as writer:
        writer.log("x", 1.0, step=1)
        raise RuntimeError("boom")
    assert store.status(ids["r/0"]) == "failed"
    assert "boom" in store.runs()[0]["error"]
    assert store.metric_rows(ids["r/0"], "x") == []
    assert store.connection.execute("SELECT COUNT(*) FROM staged_metrics").fetchone()[0] == 0
    assert store.reset_run(ids["r/0"]) == 2  # a new attempt
    assert store.status(ids["r/0"]) == "pending" and store.runs()[0]["error"] is None


def test_a_redone_run_replaces_its_rows(tmp_path):
    store, _, ids = _store(tmp_path)
    for value in (1.0, 2.0):
        with store.writer(ids["r/0"], batch_size=1) as writer:
            writer.log("x", value, step=1)
            writer.log("y", value, step=1)
    assert store.metric_rows(ids["r/0"], "x") == [(1, None, 2.0)]
    assert store.metric_names(ids["r/0"]) == ["x", "y"]
    assert store.runs()[0]["attempts"] == 2
    store.fail_run(ids["r/0"], "made up")  # a failed run holds no rows
    assert store.metric_names(ids["r/0"]) == []


def test_identities_are_stored_with_their_hash(tmp_path):
    store = ResultsStore(tmp_path / "results.sqlite")
    experiment = store.add_experiment("demo", "")
    identity = json.dumps({"config": {"epsilon": 0.2}}, sort_keys=True)
    store.add_runs(experiment, [("r/0", "q-learning", "hallway", 0, "{}")], {"r/0": identity})
    assert store.identities(experiment) == {"r/0": (identity_hash(identity), identity)}
    assert store.runs()[0]["identity_json"] == {"config": {"epsilon": 0.2}}


def test_running_runs_are_marked_failed_on_resume(tmp_path):
    store, experiment, ids = _store(tmp_path, runs=2)
    store.start_run(ids["r/0"])
    assert store.mark_interrupted(experiment, "killed") == 1
    assert store.statuses(experiment) == {"r/0": "failed", "r/1": "pending"}


def test_csv_and_monitor_export(tmp_path):
    store, _, ids = _store(tmp_path)
    with store.writer(ids["r/0"]) as writer:
        for episode, (ret, length) in enumerate([(1.0, 4), (1000.0, 5)]):
            writer.log("rollout/episode_return", ret, step=9, episode=episode)
            writer.log("rollout/episode_length", length, step=9, episode=episode)
            writer.log("rollout/episode_time", 0.5, step=9, episode=episode)
    files = store.export_csv(tmp_path / "csv")
    names = sorted(path.name for path in files)
    assert names == ["metrics.csv", "run00001.monitor.csv", "runs.csv"]
    with open(tmp_path / "csv" / "metrics.csv") as handle:
        assert len(list(csv.DictReader(handle))) == 6
    monitor = (tmp_path / "csv" / "monitor" / "run00001.monitor.csv").read_text().splitlines()
    assert monitor[0].startswith("#") and json.loads(monitor[0][1:])["env_id"] == "hallway"
    assert monitor[1:] == ["r,l,t", "1.0,4,0.5", "1000.0,5,0.5"]


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None,
                    reason="tensorboard is not installed")
def test_tensorboard_export(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    store, _, ids = _store(tmp_path)
    with store.writer(ids["r/0"]) as writer:
        writer.log("eval/gap", 0.25, step=7)
        writer.log("eval/gap", 0.125, step=9)
    folders = export_tensorboard(store, tmp_path / "tb")
    events = EventAccumulator(str(folders[0]))
    events.Reload()
    scalars = [(event.step, event.value) for event in events.Scalars("eval/gap")]
    assert scalars == [(7, 0.25), (9, 0.125)]


def test_tensorboard_export_says_what_is_missing(tmp_path, monkeypatch):
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *args: None if name == "tensorboard" else real_find_spec(name, *args),
    )
    store, _, _ = _store(tmp_path)
    with pytest.raises(RuntimeError, match="pip install tensorboard"):
        export_tensorboard(store, tmp_path / "tb")


def test_series_are_read_as_rows_after_the_rows_of_their_name(tmp_path):
    store, _, ids = _store(tmp_path)
    with store.writer(ids["r/0"]) as writer:
        writer.log("x", 1.5, step=0, episode=0)
        writer.log_series("x", [3, 7], [1, 2], [2.5, -1.0])
        writer.log_series("y", np.array([4]), np.array([0]), np.array([9.0]))
        with pytest.raises(ValueError, match=r"series 'z'.*one length"):
            writer.log_series("z", [1, 2], [0], [1.0, 2.0])
    assert store.metric_rows(ids["r/0"], "x") == [(0, 0, 1.5), (3, 1, 2.5), (7, 2, -1.0)]
    assert store.metric_rows(ids["r/0"], "y") == [(4, 0, 9.0)]
    assert store.metric_names(ids["r/0"]) == ["x", "y"]
    steps, _, values = store.series(ids["r/0"], "x")[0]
    assert steps.dtype == np.int64 and values.dtype == np.float64
    store.export_csv(tmp_path / "csv")
    with open(tmp_path / "csv" / "metrics.csv", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))[1:]
    assert [row[1:] for row in rows] == [["0", "0", "x", "1.5"], ["3", "1", "x", "2.5"],
                                         ["7", "2", "x", "-1.0"], ["4", "0", "y", "9.0"]]


def test_a_failed_or_redone_run_keeps_no_series(tmp_path):
    store, _, ids = _store(tmp_path)
    run = ids["r/0"]
    with pytest.raises(RuntimeError), store.writer(run) as writer:
        writer.log_series("x", [1], [0], [1.0])
        raise RuntimeError("boom")
    assert store.metric_names(run) == [] and store.status(run) == "failed"
    with store.writer(run) as writer:
        writer.log_series("x", [1], [0], [1.0])
    store.reset_run(run)
    assert store.metric_names(run) == []


def test_many_attempts_start_and_finish_in_one_transaction_each(tmp_path):
    store, _, ids = _store(tmp_path, runs=3)
    attempts = store.reset_runs(ids.values())
    pairs = [(ids[f"r/{i}"], attempts[ids[f"r/{i}"]]) for i in range(3)]
    pairs[2] = (pairs[2][0], pairs[2][1] + 5)  # not this run's attempt
    assert store.start_runs(pairs) == [True, True, False]
    finished = [(run, attempt, [(run, 1, None, "x", float(run))], 0.1, {"k": run},
                 [("y", [1], [0], [2.0])]) for run, attempt in pairs]  # fmt: skip
    finished[1] = (finished[1][0], finished[1][1] - 1, *finished[1][2:])  # stale by now
    assert store.finish_attempts(finished[:2]) == [True, False]
    statuses = {run["key"]: run["status"] for run in store.runs()}
    assert statuses == {"r/0": "finished", "r/1": "running", "r/2": "pending"}
    assert store.metric_rows(ids["r/0"], "y") == [(1, 0, 2.0)]
    assert store.metric_names(ids["r/1"]) == []


def test_a_format_1_store_is_upgraded_in_place(tmp_path):
    store, experiment, ids = _store(tmp_path)
    with store.writer(ids["r/0"]) as writer:
        writer.log("x", 1.0, step=1)
    store.connection.executescript(
        "DROP TABLE series; UPDATE rlcore_store SET version = 1;"
    )  # what rlcore 0.2.0 wrote
    store.close()
    with ResultsStore(tmp_path / "results.sqlite") as reopened:
        marker = reopened.connection.execute("SELECT version FROM rlcore_store").fetchone()
        assert marker == (2,)
        assert reopened.metric_rows(ids["r/0"], "x") == [(1, None, 1.0)]
        assert reopened.statuses(experiment) == {"r/0": "finished"}
