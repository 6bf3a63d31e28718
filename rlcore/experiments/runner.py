"""The experiment runner: every run of a grid, on one of three backends, resumable.

Backends (:data:`BACKENDS`):

- ``"serial"``: one run after another in this process;
- ``"process"`` (the default): a pool of spawned worker processes, one per core; each
  worker opens its own SQLite connection and ends within :data:`PARENT_POLL_SECONDS` of
  its runner, however the runner ends (SIGKILL included);
- ``"ray"``: Ray tasks, on a local cluster started by ``ray.init()`` or on the cluster at
  ``address``.

One runner per folder: :func:`run_experiment` holds :func:`runner_lock`, an OS lock beside
the store, from start to end; a second runner is refused with
:class:`~rlcore.experiments.store.StoreLockedError` naming the holder.

Each run's seed is spawned from the root seed (:func:`~rlcore.experiments.spec.expand_runs`),
so every backend gives the same per-seed results. Re-running an experiment in the same
folder resumes it, if the folder holds that same experiment: every run's identity (its
whole resolved configuration, :func:`~rlcore.experiments.spec.run_identity`) is
compared with the stored one before anything runs, and a folder holding another experiment
or other runs of this one is refused (:class:`~rlcore.experiments.store.StoreMismatchError`,
naming the first run that differs and what changed). Finished runs are skipped; every
other run (failed, pending, or left ``running`` by a killed runner or worker) is redone
from scratch in a new attempt, whose number fences out any older attempt still at work.
Ctrl-C stops the runner and keeps every finished run.

Seeds in batches: the runs of one cell (one learner configuration on one env, differing
only in their seed) whose learner can (:func:`~rlcore.experiments.runs.batchable`: the
tabular learners, a step budget, epsilon-greedy or greedy exploration) run as batches of up
to :data:`BATCH_SEEDS` seeds, each batch one job of a worker
(:func:`~rlcore.experiments.runs.execute_batch`), with every run's rows and result equal to
those of the run alone (wall times aside). A batch finishes its runs together; an
interrupted batch is redone whole on resume. ``batch=False`` runs every seed alone.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, NamedTuple

from filelock import FileLock, Timeout
from tqdm import tqdm

from rlcore.experiments.preflight import MAX_RUNS, check_experiment
from rlcore.experiments.runs import batchable, execute_batch, execute_run
from rlcore.experiments.spec import (
    BACKENDS,
    Experiment,
    RunSpec,
    expand_runs,
    identity_changes,
    identity_json,
    run_identity,
)
from rlcore.experiments.store import (
    STORE_NAME,
    ResultsStore,
    StoreLockedError,
    StoreMismatchError,
    identity_hash,
)
from rlcore.experiments.threads import chosen_threads, prepare_worker

__all__ = ["BACKENDS", "PARENT_POLL_SECONDS", "ExperimentResult", "run_experiment", "runner_lock"]

LOCK_NAME = STORE_NAME + ".lock"
"""The runner's lock file, beside the store (it stays empty: some locks truncate it)."""
HOLDER_NAME = STORE_NAME + ".holder"
"""Who holds the lock: pid, host and since when, as JSON; removed when the runner ends."""
PARENT_POLL_SECONDS = 0.25
"""How often a process-backend worker checks that its runner is still alive."""
BATCH_SEEDS = 256
"""The most seeds of one cell in one batch (:func:`rlcore.experiments.runs.execute_batch`)."""


class Task(NamedTuple):
    """What a worker receives."""

    store: str
    """The store's path."""
    run: int
    """The run's id."""
    spec: str
    """The run's JSON (:meth:`~rlcore.experiments.spec.RunSpec.to_json`)."""
    attempt: int
    """The attempt this task is (:meth:`~rlcore.experiments.store.ResultsStore.reset_run`)."""


Job = tuple[Task, ...]
"""What one worker call does: one run, or the runs of one cell as a batch (same store)."""


def _jobs(tasks: Sequence[Task], workers: int) -> list[Job]:
    """The tasks as jobs: the runs of a cell whose seeds can batch, in batches; others alone.

    A cell's runs are split into as many batches as there are workers (so that a cell keeps
    every worker busy), of at most :data:`BATCH_SEEDS` seeds each, in seed order.
    """
    cells: dict[str, list[Task]] = {}
    jobs: list[Job] = []
    for task in tasks:
        spec = RunSpec.from_json(task.spec)
        if batchable(spec):
            cell = json.loads(task.spec)
            for name in ("key", "seed", "seed_index"):
                cell.pop(name)
            cells.setdefault(json.dumps(cell, sort_keys=True), []).append(task)
        else:
            jobs.append((task,))
    for cell_tasks in cells.values():
        size = min(BATCH_SEEDS, -(-len(cell_tasks) // max(workers, 1)))
        jobs.extend(tuple(cell_tasks[i : i + size]) for i in range(0, len(cell_tasks), size))
    return jobs


@dataclass(frozen=True)
class ExperimentResult:
    """What one invocation of the runner did (a refused one raises instead, running nothing)."""

    folder: Path
    """The experiment's folder."""
    store: Path
    """The SQLite results store."""
    total: int
    """Runs in the experiment."""
    skipped: int
    """Runs already finished before this invocation."""
    finished: int
    """Runs finished by this invocation: each committed its rows and status together."""
    failed: int
    """Runs that failed in this invocation: their error is recorded, their rows dropped, and
    the next invocation redoes them from scratch."""
    interrupted: bool
    """Whether Ctrl-C (or a dead worker pool) stopped it before every run was done."""
    seconds: float
    """Wall time of this invocation."""

    @property
    def complete(self) -> bool:
        """Whether every run of the experiment is finished."""
        return self.skipped + self.finished == self.total


# -- one runner per folder --------------------------------------------------------------
@contextmanager
def runner_lock(folder: str | Path) -> Iterator[None]:
    """Hold the folder's runner lock (an OS file lock) for the body of the ``with``.

    Released on exit, exception or Ctrl-C; the OS releases it when the process is killed.
    Raises :class:`~rlcore.experiments.store.StoreLockedError`, naming the folder and the
    holder (pid, host, since when), when another process holds it.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(folder / LOCK_NAME), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise StoreLockedError(
            f"{folder} is in use by another runner ({_holder(folder / HOLDER_NAME)}); "
            "wait for it to end or use another --out folder"
        ) from None
    holder = folder / HOLDER_NAME
    try:
        since = datetime.now().astimezone().isoformat(timespec="seconds")
        staging = holder.with_name(f"{HOLDER_NAME}.{os.getpid()}.tmp")
        staging.write_text(
            json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": since}),
            encoding="utf-8",
        )
        os.replace(staging, holder)  # a reader sees no holder or a whole one
        yield
    finally:
        holder.unlink(missing_ok=True)
        lock.release()


def _holder(path: Path) -> str:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return f"pid {data['pid']} on host {data['host']}, since {data['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "holder unknown"


# -- the runs still to do ---------------------------------------------------------------
def _prepare(
    experiment: Experiment, folder: Path, source_text: str
) -> tuple[ResultsStore, int, list[Task], int]:
    """Open the store, refuse another experiment, register the runs, open new attempts."""
    store = ResultsStore(folder / STORE_NAME)
    try:
        specs = expand_runs(experiment)
        identities = {s.key: identity_json(run_identity(s, experiment.seed)) for s in specs}
        _refuse_other_experiments(store, folder, experiment.name, identities)
        experiment_id = store.add_experiment(experiment.name, source_text)
        rows = [(s.key, s.learner, s.env.label, s.seed, s.to_json()) for s in specs]
        ids = store.add_runs(experiment_id, rows, identities)
        statuses = store.statuses(experiment_id)
        todo = [s for s in specs if statuses[s.key] != "finished"]
        attempts = store.reset_runs(ids[s.key] for s in todo)  # fences out older attempts
        tasks = [Task(str(store.path), ids[s.key], s.to_json(), attempts[ids[s.key]]) for s in todo]
    except BaseException:
        store.close()
        raise
    return store, experiment_id, tasks, len(specs) - len(tasks)


def _refuse_other_experiments(
    store: ResultsStore, folder: Path, name: str, identities: Mapping[str, str]
) -> None:
    """StoreMismatchError unless the store is empty or holds exactly these runs of ``name``."""
    experiments = {n: i for i, n in store.experiments()}
    other = next((n for n in experiments if n != name), None)
    if other is not None:
        raise StoreMismatchError(
            f"{folder} holds experiment {other!r}, not {name!r}; use a new --out folder"
        )
    stored = store.identities(experiments[name]) if name in experiments else {}
    difference = _first_difference(stored, identities) if stored else None
    if difference is not None:
        raise StoreMismatchError(
            f"{folder} holds other runs of experiment {name!r}: {difference}; only an "
            "unchanged experiment resumes, so use a new --out folder"
        )


def _first_difference(
    stored: Mapping[str, tuple[str | None, str | None]], identities: Mapping[str, str]
) -> str | None:
    for key, text in identities.items():
        if key not in stored:
            return f"run {key!r} is new"
        digest, old = stored[key]
        if digest != identity_hash(text):
            changes = identity_changes(json.loads(old), json.loads(text)) if old else []
            what = ", ".join(changes) or ("its identity" if old else "no identity recorded")
            return f"run {key!r} changed ({what})"
    missing = next((key for key in stored if key not in identities), None)
    return None if missing is None else f"run {missing!r} is no longer in the experiment"


def run_experiment(
    experiment: Experiment,
    folder: str | Path,
    *,
    backend: str = "process",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    source_text: str = "",
    check: bool = True,
    max_runs: int | None = MAX_RUNS,
    threads: int | None = None,
    batch: bool = True,
) -> ExperimentResult:
    """Run (or resume) ``experiment`` with its store in ``folder``; return what happened.

    Raises, before anything is written: ExperimentError when the experiment does not pass
    :func:`~rlcore.experiments.preflight.check_experiment` (``check=False`` skips it, for a
    caller that has just run it; ``max_runs=None`` accepts any size), StoreLockedError when
    another runner holds the folder, StoreMismatchError when it holds another experiment or
    other runs of this one, and StoreError when its store is damaged or not an rlcore store.
    ``threads``: torch's threads in each worker process (default: the rules of
    :mod:`rlcore.experiments.threads`, one unless the environment says otherwise); the serial
    backend leaves this process's torch as it is. ``batch``: run the seeds of a cell in
    batches where the learner can (module docstring); False runs every seed alone.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if check:
        check_experiment(experiment, backend=backend, folder=folder, max_runs=max_runs)
    folder = Path(folder)
    started = time.perf_counter()
    with runner_lock(folder):
        store, experiment_id, tasks, skipped = _prepare(experiment, folder, source_text)
        counts = {"finished": 0, "failed": 0}
        interrupted = False
        bar = tqdm(total=len(tasks) + skipped, initial=skipped, unit="run",
                   disable=not progress, desc=experiment.name)
        try:
            jobs = _dispatch(backend, tasks, workers, address, progress, threads, batch)
            for status in jobs:
                counts[status] = counts.get(status, 0) + 1
                bar.update(1)
        except (KeyboardInterrupt, BrokenProcessPool) as error:
            interrupted = True
            ctrl_c = isinstance(error, KeyboardInterrupt)
            reason = "interrupted (Ctrl-C)" if ctrl_c else "worker died"
            store.mark_interrupted(experiment_id, f"{reason}; redone on resume")
        finally:
            bar.close()
            store.close()
    return ExperimentResult(
        folder,
        folder / STORE_NAME,
        len(tasks) + skipped,
        skipped,
        counts["finished"],
        counts["failed"],
        interrupted,
        time.perf_counter() - started,
    )


# -- backends ---------------------------------------------------------------------------
def _dispatch(
    backend: str,
    tasks: Sequence[Task],
    workers: int | None,
    address: str | None,
    progress: bool = False,
    threads: int | None = None,
    batch: bool = True,
) -> Iterator[str]:
    if not tasks:
        return iter(())
    count = 1 if backend == "serial" else workers or os.cpu_count() or 1
    jobs = _jobs(tasks, count) if batch else [(task,) for task in tasks]
    if backend == "serial":  # one job at a time: a bar within each lone run too
        return (status for job in jobs for status in _execute_job(job, progress))
    if backend == "process":
        return _run_processes(jobs, count, threads)
    return _run_ray(jobs, address, workers, threads)


def _execute_job(job: Job, progress: bool = False) -> list[str]:
    """A job's runs, by ``execute_run`` or ``execute_batch``; each run's status.

    What the pools and Ray call.
    """
    if len(job) == 1:
        task = job[0]
        return [execute_run(task.store, task.run, task.spec, progress, attempt=task.attempt)]
    return execute_batch(job[0].store, [(task.run, task.spec, task.attempt) for task in job])


def _watch_parent() -> None:
    """Worker initializer: end this worker (``os._exit``) soon after its runner is gone.

    A daemon thread polls, every :data:`PARENT_POLL_SECONDS`, the sentinel multiprocessing
    gives a spawned child (a pipe whose other end dies with the parent, SIGKILL included),
    or, for a process without one, whether its parent pid changed.
    """
    parent = multiprocessing.parent_process()
    parent_pid = os.getppid()

    def watch() -> None:
        while parent.is_alive() if parent is not None else os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="rlcore-watch-runner", daemon=True).start()


def _start_worker(threads: int | None) -> None:
    """Worker initializer: torch's threads (:mod:`~rlcore.experiments.threads`), the watch."""
    prepare_worker(threads)
    _watch_parent()


def _run_processes(
    jobs: Sequence[Job], workers: int, threads: int | None = None
) -> Iterator[str]:
    """Spawned workers (safe on every platform); yield each run's status as its job ends."""
    pool = ProcessPoolExecutor(
        min(workers, len(jobs)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(threads,),
    )
    futures: set[Future[list[str]]] = set()
    try:
        futures = {pool.submit(_execute_job, job) for job in jobs}
        yield from _as_completed(futures, Future.result)
    except BaseException:  # Ctrl-C, a dead worker, or the loop abandoned
        _stop_workers(pool)
        raise
    finally:
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now, before they take another job.

    A worker that Ctrl-C reaches hands its KeyboardInterrupt back as its job's error and takes
    the next job already in the pool's call queue, which ``cancel`` cannot reach
    (CPython issue 125886): ``shutdown(wait=True)`` then waited for that whole run. The runs a
    worker leaves ``running`` are marked failed by the runner and redone on resume, as after a
    SIGKILL; the store's attempts fence out anything a dying worker wrote.
    """
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.terminate()


def _as_completed(pending: set[Any], result: Callable[[Any], list[str]]) -> Iterator[str]:
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for future in done:
            yield from result(future)


def _run_ray(
    jobs: Sequence[Job], address: str | None, workers: int | None, threads: int | None = None
) -> Iterator[str]:
    """Ray tasks; ``address`` joins a running cluster, else a local one is started.

    A task that outlives its driver cannot write: a later runner's attempt fences it out.
    Each task's torch gets :func:`~rlcore.experiments.threads.chosen_threads` threads.
    """
    try:
        import ray
    except ImportError:  # pragma: no cover - depends on the extra
        raise RuntimeError("the ray backend needs Ray: pip install 'rlcore[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is not None:
            options["address"] = address
        elif workers is not None:
            options["num_cpus"] = workers
        ray.init(**options)
    count = chosen_threads(threads)
    environment = {"env_vars": {"OMP_NUM_THREADS": str(count)}} if count is not None else {}
    remote = ray.remote(num_cpus=1, max_retries=0, runtime_env=environment)(_execute_job)
    pending = [remote.remote(job) for job in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for reference in done:
                yield from (str(status) for status in ray.get(reference))
    finally:
        for reference in pending:
            ray.cancel(reference, force=True)
        if started_here:
            ray.shutdown()
