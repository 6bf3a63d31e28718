"""The results store: one SQLite file per experiment, in WAL mode, safe for parallel workers.

Tables:

- ``experiments(id, name, spec, created)``: the experiment's source text;
- ``runs(id, experiment, key, learner, env, seed, config, status, started, ended,
  wall_time, versions, error, result)``: one row per run; ``status`` is ``pending``,
  ``running``, ``finished`` or ``failed``; ``config`` is the run's JSON
  (:meth:`RunSpec.to_json`); ``result`` a small JSON of final arrays (values, policy);
- ``metrics(run, step, episode, name, value)``: everything logged while learning.

Workers write metrics through :class:`MetricWriter`, one transaction per batch, so a killed
worker loses at most its current batch and never corrupts the file; the run turns
``finished`` in the same transaction as its last batch.

>>> import tempfile, pathlib
>>> store = ResultsStore(pathlib.Path(tempfile.mkdtemp()) / "results.sqlite")
>>> experiment = store.add_experiment("demo", "")
>>> run = store.add_runs(experiment, [("a/0", "q-learning", "hallway", 7, "{}")])["a/0"]
>>> with store.writer(run, batch_size=2) as writer:
...     writer.log("eval/return", 1.0, step=10)
...     writer.log("eval/return", 2.0, step=20)
...     writer.finish({"values": [1.0]})
>>> store.metric_rows(run, "eval/return")
[(10, None, 1.0), (20, None, 2.0)]
>>> store.status(run)
'finished'
"""

from __future__ import annotations

import csv
import json
import os
import sqlite3
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any

__all__ = [
    "STORE_NAME",
    "MetricWriter",
    "ResultsStore",
    "connect",
    "export_tensorboard",
    "package_versions",
    "transaction",
]

STORE_NAME = "results.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS experiments (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, spec TEXT NOT NULL, created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY, experiment INTEGER NOT NULL REFERENCES experiments(id),
    key TEXT NOT NULL, learner TEXT NOT NULL, env TEXT NOT NULL, seed INTEGER NOT NULL,
    config TEXT NOT NULL, status TEXT NOT NULL DEFAULT 'pending', started REAL, ended REAL,
    wall_time REAL, versions TEXT, error TEXT, result TEXT,
    attempts INTEGER NOT NULL DEFAULT 0, worker INTEGER,
    UNIQUE (experiment, key)
);
CREATE TABLE IF NOT EXISTS metrics (
    run INTEGER NOT NULL REFERENCES runs(id), step INTEGER, episode INTEGER,
    name TEXT NOT NULL, value REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS metrics_by_run ON metrics (run, name);
"""


def package_versions() -> dict[str, str | None]:
    """Installed versions of rlcore, numpy, gymnasium and torch (None when absent).

    Read from package metadata, so torch is never imported just to learn its version.
    """
    versions: dict[str, str | None] = {}
    for name in ("rlcore", "numpy", "gymnasium", "torch"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    versions["python"] = sys.version.split()[0]
    return versions


@contextmanager
def transaction(connection: sqlite3.Connection) -> Iterator[None]:
    """One explicit write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error)."""
    connection.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        connection.execute("ROLLBACK")
        raise
    connection.execute("COMMIT")


def connect(path: str | Path) -> sqlite3.Connection:
    """Open the store with WAL journaling and a generous busy timeout."""
    connection = sqlite3.connect(str(path), timeout=60.0, isolation_level=None)
    connection.execute("PRAGMA journal_mode=WAL")
    connection.execute("PRAGMA synchronous=NORMAL")
    connection.execute("PRAGMA busy_timeout=60000")
    return connection


class ResultsStore:
    """The experiment's SQLite file; each process opens its own (never share a connection)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.connection = connect(self.path)
        self.connection.executescript(_SCHEMA)

    def close(self) -> None:
        """Close the connection."""
        self.connection.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- experiments and runs -------------------------------------------------------------
    def add_experiment(self, name: str, spec: str) -> int:
        """The id of experiment ``name``, created with ``spec`` if new."""
        self.connection.execute(
            "INSERT OR IGNORE INTO experiments (name, spec, created) VALUES (?, ?, ?)",
            (name, spec, time.time()),
        )
        row = self.connection.execute("SELECT id FROM experiments WHERE name = ?", (name,))
        return int(row.fetchone()[0])

    def add_runs(
        self, experiment: int, runs: Iterable[tuple[str, str, str, int, str]]
    ) -> dict[str, int]:
        """Insert (key, learner, env, seed, config) rows not yet present; return key -> id."""
        with transaction(self.connection):
            self.connection.executemany(
                "INSERT OR IGNORE INTO runs (experiment, key, learner, env, seed, config) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                [(experiment, *run) for run in runs],
            )
        rows = self.connection.execute(
            "SELECT key, id FROM runs WHERE experiment = ?", (experiment,)
        )
        return {key: int(run_id) for key, run_id in rows}

    def status(self, run: int) -> str:
        """The status of run ``run``."""
        return str(
            self.connection.execute("SELECT status FROM runs WHERE id = ?", (run,)).fetchone()[0]
        )

    def statuses(self, experiment: int) -> dict[str, str]:
        """Key -> status for every run of ``experiment``."""
        rows = self.connection.execute(
            "SELECT key, status FROM runs WHERE experiment = ?", (experiment,)
        )
        return {key: status for key, status in rows}

    def mark_interrupted(self, experiment: int, message: str) -> int:
        """Mark the runs left ``running`` (their worker died) as failed; return how many."""
        with transaction(self.connection):
            cursor = self.connection.execute(
                "UPDATE runs SET status = 'failed', error = ? "
                "WHERE experiment = ? AND status = 'running'",
                (message, experiment),
            )
        return cursor.rowcount

    def reset_run(self, run: int) -> None:
        """Forget a failed run's metrics, so that re-running it starts clean."""
        with transaction(self.connection):
            self.connection.execute("DELETE FROM metrics WHERE run = ?", (run,))
            self.connection.execute(
                "UPDATE runs SET status = 'pending', started = NULL, ended = NULL, error = NULL, "
                "result = NULL WHERE id = ?",
                (run,),
            )

    def start_run(self, run: int) -> None:
        """Mark ``run`` running, with its start time and the package versions."""
        with transaction(self.connection):
            self.connection.execute(
                "UPDATE runs SET status = 'running', started = ?, versions = ?, worker = ?, "
                "attempts = attempts + 1 WHERE id = ?",
                (time.time(), json.dumps(package_versions()), os.getpid(), run),
            )

    def fail_run(self, run: int, error: str) -> None:
        """Mark ``run`` failed with ``error``."""
        with transaction(self.connection):
            self.connection.execute(
                "UPDATE runs SET status = 'failed', ended = ?, error = ? WHERE id = ?",
                (time.time(), error, run),
            )

    def writer(self, run: int, *, batch_size: int = 1000) -> MetricWriter:
        """A batched metric writer for ``run`` (marks it running)."""
        self.start_run(run)
        return MetricWriter(self.connection, run, batch_size)

    # -- reading --------------------------------------------------------------------------
    def runs(self, experiment: int | None = None) -> list[dict[str, Any]]:
        """Every run as a dict of its columns (config, versions and result parsed)."""
        query = "SELECT * FROM runs" + (" WHERE experiment = ?" if experiment is not None else "")
        cursor = self.connection.execute(query, () if experiment is None else (experiment,))
        names = [column[0] for column in cursor.description]
        rows = []
        for values in cursor:
            row = dict(zip(names, values, strict=True))
            for column in ("config", "versions", "result"):
                row[column] = json.loads(row[column]) if row[column] else None
            rows.append(row)
        return rows

    def experiments(self) -> list[tuple[int, str]]:
        """(id, name) of every experiment in the store."""
        return [
            (int(i), str(n)) for i, n in self.connection.execute("SELECT id, name FROM experiments")
        ]

    def metric_rows(self, run: int, name: str) -> list[tuple[int | None, int | None, float]]:
        """(step, episode, value) of metric ``name`` of ``run``, in logging order."""
        cursor = self.connection.execute(
            "SELECT step, episode, value FROM metrics WHERE run = ? AND name = ? ORDER BY rowid",
            (run, name),
        )
        return [(step, episode, float(value)) for step, episode, value in cursor]

    def metric_names(self, run: int) -> list[str]:
        """The distinct metric names of ``run``."""
        cursor = self.connection.execute("SELECT DISTINCT name FROM metrics WHERE run = ?", (run,))
        return sorted(name for (name,) in cursor)

    # -- export ---------------------------------------------------------------------------
    def export_csv(self, folder: str | Path) -> list[Path]:
        """Write runs.csv, metrics.csv and one SB3-style ``monitor/<run>.monitor.csv`` per run."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        runs = self.runs()
        columns = ["id", "key", "learner", "env", "seed", "status", "started", "ended", "wall_time"]
        with open(folder / "runs.csv", "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow([*columns, "config"])
            for run in runs:
                writer.writerow([*(run[c] for c in columns), json.dumps(run["config"])])
        with open(folder / "metrics.csv", "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["run", "step", "episode", "name", "value"])
            writer.writerows(
                self.connection.execute(
                    "SELECT run, step, episode, name, value FROM metrics ORDER BY rowid"
                )
            )
        written = [folder / "runs.csv", folder / "metrics.csv"]
        for run in runs:
            written.append(self._export_monitor(folder / "monitor", run))
        return written

    def _export_monitor(self, folder: Path, run: dict[str, Any]) -> Path:
        """Stable-Baselines3's monitor.csv: a JSON comment line, then r, l, t per episode."""
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"run{run['id']:05d}.monitor.csv"
        returns = self.metric_rows(run["id"], "rollout/episode_return")
        lengths = self.metric_rows(run["id"], "rollout/episode_length")
        times = self.metric_rows(run["id"], "rollout/episode_time")
        header = {"t_start": run["started"] or 0.0, "env_id": run["env"], "key": run["key"]}
        with open(path, "w", newline="", encoding="utf-8") as handle:
            handle.write("#" + json.dumps(header) + "\n")
            writer = csv.writer(handle)
            writer.writerow(["r", "l", "t"])
            for index, (_, _, value) in enumerate(returns):
                length = int(lengths[index][2]) if index < len(lengths) else ""
                elapsed = round(times[index][2], 6) if index < len(times) else ""
                writer.writerow([value, length, elapsed])
        return path


class MetricWriter:
    """Buffers (step, episode, name, value) rows and writes them one transaction per batch."""

    def __init__(self, connection: sqlite3.Connection, run: int, batch_size: int) -> None:
        self.connection, self.run, self.batch_size = connection, run, max(1, int(batch_size))
        self.rows: list[tuple[int, int | None, int | None, str, float]] = []
        self.started = time.perf_counter()
        self.finished = False

    def log(
        self, name: str, value: float, *, step: int | None = None, episode: int | None = None
    ) -> None:
        """Buffer one metric value; flush when the batch is full."""
        self.rows.append((self.run, step, episode, name, float(value)))
        if len(self.rows) >= self.batch_size:
            self.flush()

    def log_many(
        self,
        name: str,
        values: Sequence[float],
        steps: Sequence[int | None],
        episodes: Sequence[int | None],
    ) -> None:
        """Buffer many values of one metric."""
        for value, step, episode in zip(values, steps, episodes, strict=True):
            self.log(name, value, step=step, episode=episode)

    def flush(self) -> None:
        """Write the buffered rows in one transaction."""
        if not self.rows:
            return
        with transaction(self.connection):
            self.connection.executemany(
                "INSERT INTO metrics (run, step, episode, name, value) VALUES (?, ?, ?, ?, ?)",
                self.rows,
            )
        self.rows = []

    def finish(self, result: dict[str, Any] | None = None) -> None:
        """Write the last batch and mark the run finished, in one transaction."""
        wall_time = time.perf_counter() - self.started
        with transaction(self.connection):
            self.connection.executemany(
                "INSERT INTO metrics (run, step, episode, name, value) VALUES (?, ?, ?, ?, ?)",
                self.rows,
            )
            self.connection.execute(
                "UPDATE runs SET status = 'finished', ended = ?, wall_time = ?, result = ?, "
                "error = NULL WHERE id = ?",
                (time.time(), wall_time, json.dumps(result or {}), self.run),
            )
        self.rows = []
        self.finished = True

    def __enter__(self) -> MetricWriter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if kind is None:
            if not self.finished:
                self.finish()
            return
        self.flush()
        message = f"{kind.__name__}: {error}"
        with transaction(self.connection):
            self.connection.execute(
                "UPDATE runs SET status = 'failed', ended = ?, error = ? WHERE id = ?",
                (time.time(), message, self.run),
            )


def export_tensorboard(store: ResultsStore, folder: str | Path) -> list[Path]:
    """Write one TensorBoard event folder per run (needs the ``tensorboard`` package).

    Scalars are the metrics table, with the metric name as the tag and the step (or, for
    per-episode metrics without a step, the episode) as the step. Written with
    tensorboard's own event-file writer, so neither torch nor TensorFlow is needed.
    """
    import importlib.util

    if importlib.util.find_spec("tensorboard") is None:
        raise RuntimeError(
            "TensorBoard export needs the tensorboard package: pip install tensorboard"
        )
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    folder = Path(folder)
    written = []
    for run in store.runs():
        target = folder / f"run{run['id']:05d}"
        writer = EventFileWriter(str(target))
        for name in store.metric_names(run["id"]):
            for step, episode, value in store.metric_rows(run["id"], name):
                summary = Summary(value=[Summary.Value(tag=name, simple_value=float(value))])
                position = step if step is not None else episode
                writer.add_event(
                    Event(wall_time=time.time(), step=int(position or 0), summary=summary)
                )
        writer.close()
        written.append(target)
    return written
