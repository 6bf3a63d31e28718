"""The results store: one SQLite file per experiment folder, a faithful record of its runs.

Tables:

- ``rlcore_store(format, version)``: the marker that makes the file an rlcore store;
- ``experiments(id, name, spec, created)``: the experiment's source text;
- ``runs(id, experiment, key, identity, identity_json, learner, env, seed, config, status,
  started, ended, wall_time, versions, error, result, attempts, worker)``: one row per run;
  ``status`` is ``pending``, ``running``, ``finished`` or ``failed``; ``identity_json`` is the
  run's whole resolved configuration as canonical JSON and ``identity`` its SHA-256;
  ``config`` is the run's JSON (:meth:`RunSpec.to_json`); ``result`` a small JSON of final
  arrays (values, policy); ``attempts`` numbers the run's attempts (the fencing token);
- ``metrics(run, step, episode, name, value)``: what finished runs logged;
- ``series(run, name, steps, episodes, "values")``: what finished runs logged in bulk (one
  row per run and name: three little-endian arrays, int64, int64 and float64, of the same
  length; :meth:`MetricWriter.log_series`), e.g. a value per episode; readers see each of
  its entries as a row of ``metrics``, after the run's ``metrics`` rows of that name;
- ``staged_metrics(run, attempt, ...)``: rows of attempts still running, written in batches.

What the record guarantees:

- **A run's rows and its status commit together.** :class:`MetricWriter` stages rows in
  batches (memory stays flat); the final transaction deletes any rows of the run, moves the
  staged rows into ``metrics`` and marks the run ``finished``. A failed run records its
  error and its rows are dropped, so no run ever holds rows from two attempts. Series are
  kept in memory (they are compact arrays) and written in the final transaction.
- **Stale attempts write nothing.** :meth:`ResultsStore.reset_run` opens a new attempt; a
  worker starts, stages and finishes only while its attempt is the run's current one and
  the run is ``running``, otherwise :class:`StaleAttemptError` and a rollback. A worker
  orphaned by a killed runner cannot touch a run that was redone since.
- **One runner per folder**: the runner holds an OS lock on the folder
  (:func:`rlcore.experiments.runner.runner_lock`); :class:`StoreLockedError` for a second.
- **A corrupt or foreign file is refused**: every SQLite error becomes :class:`StoreError`,
  one line naming the file.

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

import functools
import hashlib
import json
import os
import sqlite3
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar, cast

import numpy as np

from rlcore.experiments.export import export_csv, export_tensorboard

__all__ = [
    "STORE_NAME",
    "MetricWriter",
    "ResultsStore",
    "StaleAttemptError",
    "StoreError",
    "StoreLockedError",
    "StoreMismatchError",
    "connect",
    "export_tensorboard",
    "identity_hash",
    "package_versions",
    "transaction",
]

STORE_NAME = "results.sqlite"
FORMAT, FORMAT_VERSION = "rlcore-results", 2
"""Format 2 added the ``series`` table; a format-1 store is upgraded in place on opening."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS rlcore_store (format TEXT NOT NULL, version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS experiments (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, spec TEXT NOT NULL, created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY, experiment INTEGER NOT NULL REFERENCES experiments(id),
    key TEXT NOT NULL, identity TEXT, identity_json TEXT,
    learner TEXT NOT NULL, env TEXT NOT NULL, seed INTEGER NOT NULL,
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
CREATE TABLE IF NOT EXISTS staged_metrics (
    run INTEGER NOT NULL REFERENCES runs(id), attempt INTEGER NOT NULL, step INTEGER,
    episode INTEGER, name TEXT NOT NULL, value REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS staged_by_run ON staged_metrics (run, attempt);
CREATE TABLE IF NOT EXISTS series (
    run INTEGER NOT NULL REFERENCES runs(id), name TEXT NOT NULL, steps BLOB NOT NULL,
    episodes BLOB NOT NULL, "values" BLOB NOT NULL
);
CREATE INDEX IF NOT EXISTS series_by_run ON series (run, name);
"""

Series = tuple[str, np.ndarray, np.ndarray, np.ndarray]
"""(name, steps, episodes, values): one bulk metric of a run (:meth:`MetricWriter.log_series`)."""

Row = tuple[int, int | None, int | None, str, float]
"""(run, step, episode, name, value): one metric row."""
Finished = tuple[int, int, list[Row], float, dict[str, Any], Sequence[Series]]
"""(run, attempt, rows, wall time, result, series): a finished attempt to write."""
_SERIES_TYPES = (np.dtype("<i8"), np.dtype("<i8"), np.dtype("<f8"))


def _blob(array: np.ndarray, dtype: np.dtype[Any]) -> bytes:
    """A series array as stored: little-endian bytes of ``dtype``."""
    return np.ascontiguousarray(array, dtype=dtype).tobytes()


class StoreError(ValueError):
    """A results store that cannot be used: the message is one line naming the file."""


class StoreLockedError(StoreError):
    """Another runner holds the folder; the message names the folder and the holder."""


class StoreMismatchError(StoreError):
    """The folder holds another experiment, or other runs of this one; nothing was run."""


class StaleAttemptError(StoreError):
    """An attempt that is no longer the run's current one tried to write; nothing was written."""


_F = TypeVar("_F", bound=Callable[..., Any])


def _names_the_file(method: _F) -> _F:
    """Turn any sqlite3.DatabaseError of ``method`` into a StoreError naming the file."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except sqlite3.DatabaseError as error:
            raise StoreError(f"{self.path}: {error}") from error

    return cast(_F, wrapper)


def package_versions() -> dict[str, str | None]:
    """Installed versions of rlcore, numpy, gymnasium and torch (None when absent).

    Read from package metadata, so torch is never imported just to learn its version; read
    once per process (a run records them when it starts).
    """
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in ("rlcore", "numpy", "gymnasium", "torch"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    versions["python"] = sys.version.split()[0]
    return versions


def identity_hash(identity_json: str) -> str:
    """The SHA-256 (hex) of a run's canonical identity JSON."""
    return hashlib.sha256(identity_json.encode("utf-8")).hexdigest()


@contextmanager
def transaction(connection: sqlite3.Connection) -> Iterator[None]:
    """One explicit write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error)."""
    connection.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        if connection.in_transaction:  # some errors roll back by themselves
            connection.execute("ROLLBACK")
        raise
    connection.execute("COMMIT")


def _set_pragmas(connection: sqlite3.Connection) -> None:
    connection.execute("PRAGMA journal_mode=WAL")
    connection.execute("PRAGMA synchronous=NORMAL")
    connection.execute("PRAGMA busy_timeout=60000")


def connect(path: str | Path) -> sqlite3.Connection:
    """Open the store with WAL journaling and a generous busy timeout."""
    connection = sqlite3.connect(str(path), timeout=60.0, isolation_level=None)
    _set_pragmas(connection)
    return connection


def _open_error(path: Path, error: sqlite3.DatabaseError) -> StoreError:
    """What went wrong opening ``path``: not a database, a damaged one, or the file itself."""
    text, name = str(error), getattr(error, "sqlite_errorname", "")  # the name: Python 3.11+
    if name == "SQLITE_CORRUPT" or "malformed" in text:
        return StoreError(f"{path} is not an rlcore results store (damaged: {text})")
    if name == "SQLITE_NOTADB" or "not a database" in text:
        return StoreError(f"{path} is not an rlcore results store ({text})")
    return StoreError(f"{path}: cannot open the results store ({text})")  # busy, read-only...


class ResultsStore:
    """The experiment's SQLite file; each process opens its own (never share a connection).

    Opening checks that the file is an rlcore store (``verify`` also runs SQLite's
    ``quick_check``, a linear scan); a new or empty file becomes one. Anything else raises
    :class:`StoreError` naming the file.
    """

    def __init__(self, path: str | Path, *, verify: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.connection = sqlite3.connect(str(self.path), timeout=60.0, isolation_level=None)
        try:
            self._open(verify)
        except BaseException:
            self.connection.close()
            raise

    def _open(self, verify: bool) -> None:
        try:
            listed = self.connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            tables = {name for (name,) in listed.fetchall()}
            if tables:
                self._check_marker(tables)  # before anything changes a foreign file
                if verify:
                    problem = self.connection.execute("PRAGMA quick_check(1)").fetchone()[0]
                    if problem != "ok":
                        raise StoreError(
                            f"{self.path} is not an rlcore results store (damaged: {problem})"
                        )
            _set_pragmas(self.connection)
            if tables and "series" not in tables:  # format 1: add the table, nothing else
                self.connection.executescript(
                    f"BEGIN IMMEDIATE; {_SCHEMA} UPDATE rlcore_store SET version = "
                    f"{FORMAT_VERSION}; COMMIT;"
                )
            if not tables:
                self.connection.executescript(
                    f"BEGIN IMMEDIATE; {_SCHEMA} INSERT INTO rlcore_store SELECT "
                    f"'{FORMAT}', {FORMAT_VERSION} WHERE NOT EXISTS (SELECT 1 FROM rlcore_store);"
                    " COMMIT;"
                )
        except sqlite3.DatabaseError as error:
            raise _open_error(self.path, error) from error

    def _check_marker(self, tables: set[str]) -> None:
        if "rlcore_store" not in tables:
            older = {"experiments", "runs", "metrics"} <= tables
            why = "from an rlcore before store format 1" if older else "no rlcore_store table"
            raise StoreError(f"{self.path} is not an rlcore results store ({why})")
        row = self.connection.execute("SELECT format, version FROM rlcore_store").fetchone()
        if row is None or row[0] != FORMAT:
            found = f"format {row[0]!r}" if row else "an empty rlcore_store table"
            raise StoreError(f"{self.path} is not an rlcore results store ({found})")
        if not isinstance(row[1], int) or row[1] > FORMAT_VERSION:
            raise StoreError(
                f"{self.path} was written by a newer rlcore (store format {row[1]!r}; "
                f"this rlcore reads format {FORMAT_VERSION})"
            )

    def close(self) -> None:
        """Close the connection."""
        self.connection.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- experiments and runs -------------------------------------------------------------
    @_names_the_file
    def add_experiment(self, name: str, spec: str) -> int:
        """The id of experiment ``name``, created with ``spec`` if new."""
        self.connection.execute(
            "INSERT OR IGNORE INTO experiments (name, spec, created) VALUES (?, ?, ?)",
            (name, spec, time.time()),
        )
        row = self.connection.execute("SELECT id FROM experiments WHERE name = ?", (name,))
        return int(row.fetchone()[0])

    @_names_the_file
    def add_runs(
        self,
        experiment: int,
        runs: Iterable[tuple[str, str, str, int, str]],
        identities: Mapping[str, str] | None = None,
    ) -> dict[str, int]:
        """Insert (key, learner, env, seed, config) rows not yet present; return key -> id.

        ``identities`` maps keys to the runs' canonical identity JSON, stored with its hash.
        """
        identities = identities or {}
        rows = []
        for key, *rest in runs:
            text = identities.get(key)
            rows.append((experiment, key, text and identity_hash(text), text, *rest))
        with transaction(self.connection):
            self.connection.executemany(
                "INSERT OR IGNORE INTO runs (experiment, key, identity, identity_json, learner, "
                "env, seed, config) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                rows,
            )
        rows_by_key = self.connection.execute(
            "SELECT key, id FROM runs WHERE experiment = ?", (experiment,)
        )
        return {key: int(run_id) for key, run_id in rows_by_key}

    @_names_the_file
    def identities(self, experiment: int) -> dict[str, tuple[str | None, str | None]]:
        """Key -> (identity hash, identity JSON) of every run of ``experiment``, in id order."""
        rows = self.connection.execute(
            "SELECT key, identity, identity_json FROM runs WHERE experiment = ? ORDER BY id",
            (experiment,),
        )
        return {key: (digest, text) for key, digest, text in rows}

    @_names_the_file
    def status(self, run: int) -> str:
        """The status of run ``run``."""
        return str(
            self.connection.execute("SELECT status FROM runs WHERE id = ?", (run,)).fetchone()[0]
        )

    @_names_the_file
    def statuses(self, experiment: int) -> dict[str, str]:
        """Key -> status for every run of ``experiment``."""
        rows = self.connection.execute(
            "SELECT key, status FROM runs WHERE experiment = ?", (experiment,)
        )
        return {key: status for key, status in rows}

    @_names_the_file
    def mark_interrupted(self, experiment: int, message: str) -> int:
        """Mark the runs left ``running`` failed, dropping their staged rows; return how many."""
        with transaction(self.connection):
            self.connection.execute(
                "DELETE FROM staged_metrics WHERE run IN "
                "(SELECT id FROM runs WHERE experiment = ? AND status = 'running')",
                (experiment,),
            )
            cursor = self.connection.execute(
                "UPDATE runs SET status = 'failed', ended = ?, error = ? "
                "WHERE experiment = ? AND status = 'running'",
                (time.time(), message, experiment),
            )
        return cursor.rowcount

    @_names_the_file
    def reset_run(self, run: int) -> int:
        """Forget the run's rows and make it ``pending`` in a new attempt; return its number.

        The number is the fencing token: only a writer holding it can start, stage rows for,
        finish or fail this attempt.
        """
        return self.reset_runs([run])[run]

    @_names_the_file
    def reset_runs(self, runs: Iterable[int]) -> dict[int, int]:
        """:meth:`reset_run` of every run of ``runs`` in one transaction: run -> attempt."""
        attempts = {}
        with transaction(self.connection):
            for run in runs:
                self._drop_rows(run)
                self.connection.execute(
                    "UPDATE runs SET status = 'pending', started = NULL, ended = NULL, "
                    "wall_time = NULL, error = NULL, result = NULL, worker = NULL, "
                    "attempts = attempts + 1 WHERE id = ?",
                    (run,),
                )
                attempts[run] = self._attempt(run)
        return attempts

    @_names_the_file
    def start_run(self, run: int, attempt: int | None = None) -> int:
        """Mark ``run`` running (start time, package versions, worker pid); return the attempt.

        With ``attempt`` (from :meth:`reset_run`) the run must be ``pending`` in that attempt,
        else :class:`StaleAttemptError`; without, a new attempt is opened.
        """
        fence = "attempts = ? AND status = 'pending'"
        with transaction(self.connection):
            if attempt is None:
                self.connection.execute(
                    "UPDATE runs SET attempts = attempts + 1 WHERE id = ?", (run,)
                )
                attempt, fence = self._attempt(run), "attempts = ?"
            cursor = self.connection.execute(
                "UPDATE runs SET status = 'running', started = ?, ended = NULL, versions = ?, "
                f"worker = ? WHERE id = ? AND {fence}",
                (time.time(), json.dumps(package_versions()), os.getpid(), run, attempt),
            )
            if cursor.rowcount != 1:
                raise self._stale(run, attempt)
        return attempt

    @_names_the_file
    def start_runs(self, attempts: Sequence[tuple[int, int]]) -> list[bool]:
        """:meth:`start_run` of many (run, attempt) pairs in one transaction.

        Returns whether each started; a stale one (not ``pending`` in that attempt) does not.
        """
        versions = json.dumps(package_versions())
        with transaction(self.connection):
            return [
                self.connection.execute(
                    "UPDATE runs SET status = 'running', started = ?, ended = NULL, versions = ?,"
                    " worker = ? WHERE id = ? AND attempts = ? AND status = 'pending'",
                    (time.time(), versions, os.getpid(), run, attempt),
                ).rowcount == 1
                for run, attempt in attempts
            ]

    @_names_the_file
    def fail_run(self, run: int, error: str) -> None:
        """Mark ``run`` failed with ``error`` and drop its rows (whatever its attempt)."""
        with transaction(self.connection):
            self._drop_rows(run)
            self.connection.execute(
                "UPDATE runs SET status = 'failed', ended = ?, error = ? WHERE id = ?",
                (time.time(), error, run),
            )

    def writer(
        self, run: int, *, batch_size: int = 1000, attempt: int | None = None
    ) -> MetricWriter:
        """A metric writer for ``run``, which it marks running (see :meth:`start_run`)."""
        return MetricWriter(self, run, self.start_run(run, attempt), batch_size)

    # -- the fenced writes of one attempt (MetricWriter's) --------------------------------
    def _attempt(self, run: int) -> int:
        row = self.connection.execute("SELECT attempts FROM runs WHERE id = ?", (run,)).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run with id {run}")
        return int(row[0])

    def _drop_rows(self, run: int) -> None:
        self.connection.execute("DELETE FROM metrics WHERE run = ?", (run,))
        self.connection.execute("DELETE FROM series WHERE run = ?", (run,))
        self.connection.execute("DELETE FROM staged_metrics WHERE run = ?", (run,))

    def _stale(self, run: int, attempt: int | None) -> StaleAttemptError:
        row = self.connection.execute(
            "SELECT attempts, status FROM runs WHERE id = ?", (run,)
        ).fetchone()
        now = f"attempt {row[0]}, {row[1]}" if row else "no such run"
        return StaleAttemptError(
            f"{self.path}: run {run} attempt {attempt} is stale (the run is at {now}); "
            "nothing was written"
        )

    def _is_current(self, run: int, attempt: int) -> bool:
        return (
            self.connection.execute(
                "SELECT 1 FROM runs WHERE id = ? AND attempts = ? AND status = 'running'",
                (run, attempt),
            ).fetchone()
            is not None
        )

    @_names_the_file
    def stage_metrics(self, run: int, attempt: int, rows: list[Row]) -> None:
        """Stage ``rows`` of ``attempt`` of ``run`` (not yet its metrics); fenced."""
        with transaction(self.connection):
            if not self._is_current(run, attempt):
                raise self._stale(run, attempt)
            self.connection.executemany(
                "INSERT INTO staged_metrics (attempt, run, step, episode, name, value) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                [(attempt, *row) for row in rows],
            )

    @_names_the_file
    def finish_attempt(
        self,
        run: int,
        attempt: int,
        rows: list[Row],
        wall_time: float,
        result: dict[str, Any],
        series: Sequence[Series] = (),
    ) -> None:
        """In one fenced transaction: replace the run's rows by the attempt's, mark it finished.

        A stale attempt writes nothing (its own staged rows are dropped) and raises
        :class:`StaleAttemptError`.
        """
        if not self.finish_attempts([(run, attempt, rows, wall_time, result, series)])[0]:
            raise self._stale(run, attempt)

    @_names_the_file
    def finish_attempts(self, attempts: Sequence[Finished]) -> list[bool]:
        """:meth:`finish_attempt` of many runs in one transaction; whether each was current.

        A stale attempt among them writes nothing and leaves the others to finish.
        """
        with transaction(self.connection):
            return [self._finish(*attempt) for attempt in attempts]

    def _finish(
        self,
        run: int,
        attempt: int,
        rows: list[Row],
        wall_time: float,
        result: dict[str, Any],
        series: Sequence[Series] = (),
    ) -> bool:
        cursor = self.connection.execute(
            "UPDATE runs SET status = 'finished', ended = ?, wall_time = ?, result = ?, "
            "error = NULL WHERE id = ? AND attempts = ? AND status = 'running'",
            (time.time(), wall_time, json.dumps(result), run, attempt),
        )
        if cursor.rowcount != 1:
            self.connection.execute(
                "DELETE FROM staged_metrics WHERE run = ? AND attempt = ?", (run, attempt)
            )
            return False
        self.connection.execute("DELETE FROM metrics WHERE run = ?", (run,))
        self.connection.execute("DELETE FROM series WHERE run = ?", (run,))
        self.connection.execute(
            "INSERT INTO metrics (run, step, episode, name, value) SELECT run, step, "
            "episode, name, value FROM staged_metrics WHERE run = ? AND attempt = ? "
            "ORDER BY rowid",
            (run, attempt),
        )
        self.connection.executemany(
            "INSERT INTO metrics (run, step, episode, name, value) VALUES (?, ?, ?, ?, ?)",
            rows,
        )
        self.connection.executemany(
            'INSERT INTO series (run, name, steps, episodes, "values") VALUES (?, ?, ?, ?, ?)',
            [(run, name, *(_blob(array, dtype) for array, dtype in
                           zip(arrays, _SERIES_TYPES, strict=True)))
             for name, *arrays in series],
        )  # fmt: skip
        self.connection.execute("DELETE FROM staged_metrics WHERE run = ?", (run,))
        return True

    @_names_the_file
    def fail_attempt(self, run: int, attempt: int, message: str) -> None:
        """Mark the run failed with ``message`` and drop its rows; fenced.

        A stale attempt changes nothing but drops its own staged rows.
        """
        with transaction(self.connection):
            cursor = self.connection.execute(
                "UPDATE runs SET status = 'failed', ended = ?, error = ? "
                "WHERE id = ? AND attempts = ? AND status = 'running'",
                (time.time(), message, run, attempt),
            )
            if cursor.rowcount == 1:
                self._drop_rows(run)
            else:
                self.connection.execute(
                    "DELETE FROM staged_metrics WHERE run = ? AND attempt = ?", (run, attempt)
                )

    # -- reading --------------------------------------------------------------------------
    @_names_the_file
    def runs(self, experiment: int | None = None) -> list[dict[str, Any]]:
        """Every run as a dict of its columns (JSON columns parsed)."""
        query = "SELECT * FROM runs" + (" WHERE experiment = ?" if experiment is not None else "")
        cursor = self.connection.execute(query, () if experiment is None else (experiment,))
        names = [column[0] for column in cursor.description]
        rows = []
        for values in cursor.fetchall():
            row = dict(zip(names, values, strict=True))
            for column in ("config", "versions", "result", "identity_json"):
                row[column] = json.loads(row[column]) if row[column] else None
            rows.append(row)
        return rows

    @_names_the_file
    def experiments(self) -> list[tuple[int, str]]:
        """(id, name) of every experiment in the store."""
        rows = self.connection.execute("SELECT id, name FROM experiments ORDER BY id").fetchall()
        return [(int(i), str(n)) for i, n in rows]

    @_names_the_file
    def metric_rows(self, run: int, name: str) -> list[tuple[int | None, int | None, float]]:
        """(step, episode, value) of metric ``name`` of finished run ``run``, in logging order.

        The run's ``metrics`` rows of that name, then the entries of its series of that name.
        """
        cursor = self.connection.execute(
            "SELECT step, episode, value FROM metrics WHERE run = ? AND name = ? ORDER BY rowid",
            (run, name),
        )
        rows = [(step, episode, float(value)) for step, episode, value in cursor.fetchall()]
        for steps, episodes, values in self.series(run, name):
            rows.extend(zip(steps.tolist(), episodes.tolist(), values.tolist(), strict=True))
        return rows

    @_names_the_file
    def series(self, run: int, name: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(steps, episodes, values) arrays of each series ``name`` of run ``run``."""
        cursor = self.connection.execute(
            'SELECT steps, episodes, "values" FROM series WHERE run = ? AND name = ? '
            "ORDER BY rowid",
            (run, name),
        )
        return [
            tuple(np.frombuffer(blob, dtype=dtype) for blob, dtype in
                  zip(row, _SERIES_TYPES, strict=True))  # type: ignore[misc]
            for row in cursor.fetchall()
        ]  # fmt: skip

    @_names_the_file
    def metric_names(self, run: int) -> list[str]:
        """The distinct metric names of ``run``."""
        cursor = self.connection.execute(
            "SELECT name FROM metrics WHERE run = ? UNION SELECT name FROM series WHERE run = ?",
            (run, run),
        )
        return sorted(name for (name,) in cursor.fetchall())

    # -- export ---------------------------------------------------------------------------
    @_names_the_file
    def export_csv(self, folder: str | Path) -> list[Path]:
        """Write runs.csv, metrics.csv and one SB3-style ``monitor/<run>.monitor.csv`` per run."""
        return export_csv(self, folder)


class MetricWriter:
    """One attempt of one run: buffers rows, stages them in batches, commits them at the end.

    Nothing it logs is visible in ``metrics`` before :meth:`finish`, which replaces any rows
    of the run and marks it finished in one transaction. Every write is fenced by the
    attempt number: once the run was redone, :class:`StaleAttemptError` and nothing written.
    Leaving the ``with`` on an exception marks the attempt failed and drops its rows.
    """

    def __init__(self, store: ResultsStore, run: int, attempt: int, batch_size: int) -> None:
        self.store, self.run, self.attempt = store, run, attempt
        self.batch_size = max(1, int(batch_size))
        self.rows: list[Row] = []
        self.series: list[Series] = []
        self.started = time.perf_counter()
        self.finished = False

    def log(
        self, name: str, value: float, *, step: int | None = None, episode: int | None = None
    ) -> None:
        """Buffer one metric value; stage the batch when it is full."""
        self.rows.append((self.run, step, episode, name, float(value)))
        if len(self.rows) >= self.batch_size:
            self.flush()

    def log_series(self, name: str, steps: Any, episodes: Any, values: Any) -> None:
        """Keep a bulk metric: ``values[i]`` at ``steps[i]`` and ``episodes[i]``.

        1-D arrays of one length; written, with the rows, by :meth:`finish`.
        """
        step_array, episode_array, value_array = (
            np.ascontiguousarray(array, dtype=dtype)
            for array, dtype in zip((steps, episodes, values), _SERIES_TYPES, strict=True)
        )
        arrays = (step_array, episode_array, value_array)
        if any(array.ndim != 1 or array.shape != step_array.shape for array in arrays):
            shapes = [np.shape(array) for array in (steps, episodes, values)]
            raise ValueError(f"series {name!r}: steps, episodes and values must be 1-D of one "
                             f"length; got shapes {shapes}")  # fmt: skip
        self.series.append((name, step_array, episode_array, value_array))

    def finished_attempt(self, result: dict[str, Any] | None = None) -> Finished:
        """What :meth:`ResultsStore.finish_attempts` writes for this attempt (the rows kept)."""
        wall_time = time.perf_counter() - self.started
        return (self.run, self.attempt, self.rows, wall_time, result or {}, self.series)

    def flush(self) -> None:
        """Stage the buffered rows in one transaction (not yet the run's metrics)."""
        if self.rows:
            self.store.stage_metrics(self.run, self.attempt, self.rows)
            self.rows = []

    def finish(self, result: dict[str, Any] | None = None) -> None:
        """Commit the run's rows and mark it finished, in one fenced transaction."""
        self.store.finish_attempt(*self.finished_attempt(result))
        self.rows, self.series = [], []
        self.finished = True

    def fail(self, message: str) -> None:
        """Record ``message`` as the run's error and drop its rows (fenced)."""
        self.rows, self.series = [], []
        self.store.fail_attempt(self.run, self.attempt, message)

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
        elif not issubclass(kind, StaleAttemptError):
            self.fail(f"{kind.__name__}: {error}")
