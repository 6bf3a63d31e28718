"""The experiment runner: every run of a grid, on one of three backends, resumable.

Backends (:data:`BACKENDS`):

- ``"serial"``: one run after another in this process;
- ``"process"`` (the default): a pool of spawned worker processes, one per core; each
  worker opens its own SQLite connection;
- ``"ray"``: Ray tasks, on a local cluster started by ``ray.init()`` or on the cluster at
  ``address``.

Each run's seed is spawned from the root seed (:func:`~rlcore.evaluation.experiment.expand_runs`),
so every backend gives the same per-seed results. Re-running an experiment in the same
folder resumes it: finished runs are skipped, failed ones are retried, and a run found
``running`` (its worker was killed) is marked failed and redone. Ctrl-C stops the runner
and keeps every finished run.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

from rlcore.evaluation.experiment import Experiment, expand_runs
from rlcore.evaluation.runs import execute_run
from rlcore.evaluation.store import STORE_NAME, ResultsStore

__all__ = ["BACKENDS", "ExperimentResult", "run_experiment"]

BACKENDS = ("serial", "process", "ray")

Task = tuple[str, int, str]
"""(store path, run id, run JSON): what a worker receives."""


@dataclass(frozen=True)
class ExperimentResult:
    """What one invocation of the runner did."""

    folder: Path
    """The experiment's folder."""
    store: Path
    """The SQLite results store."""
    total: int
    """Runs in the experiment."""
    skipped: int
    """Runs already finished before this invocation."""
    finished: int
    """Runs finished by this invocation."""
    failed: int
    """Runs that failed in this invocation (retried on the next)."""
    interrupted: bool
    """Whether Ctrl-C (or a dead worker pool) stopped it before every run was done."""
    seconds: float
    """Wall time of this invocation."""

    @property
    def complete(self) -> bool:
        """Whether every run of the experiment is finished."""
        return self.skipped + self.finished == self.total


def _prepare(
    experiment: Experiment, folder: Path, source_text: str
) -> tuple[ResultsStore, int, list[Task], int]:
    """Open the store, register the runs, and return the tasks still to do."""
    store = ResultsStore(folder / STORE_NAME)
    experiment_id = store.add_experiment(experiment.name, source_text)
    specs = expand_runs(experiment)
    rows = [(s.key, s.learner, s.env.label, s.seed, s.to_json()) for s in specs]
    ids = store.add_runs(experiment_id, rows)
    store.mark_interrupted(experiment_id, "the worker stopped mid-run (killed); redone on resume")
    statuses = store.statuses(experiment_id)
    tasks, skipped = [], 0
    for spec in specs:
        if statuses[spec.key] == "finished":
            skipped += 1
            continue
        if statuses[spec.key] == "failed":
            store.reset_run(ids[spec.key])
        tasks.append((str(store.path), ids[spec.key], spec.to_json()))
    return store, experiment_id, tasks, skipped


def run_experiment(
    experiment: Experiment,
    folder: str | Path,
    *,
    backend: str = "process",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    source_text: str = "",
) -> ExperimentResult:
    """Run (or resume) ``experiment`` with its store in ``folder``; return what happened."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    folder = Path(folder)
    started = time.perf_counter()
    store, experiment_id, tasks, skipped = _prepare(experiment, folder, source_text)
    total = skipped + len(tasks)
    counts = {"finished": 0, "failed": 0}
    interrupted = False
    bar = tqdm(total=total, initial=skipped, unit="run", disable=not progress, desc=experiment.name)
    try:
        for status in _dispatch(backend, tasks, workers, address, progress):
            counts[status] = counts.get(status, 0) + 1
            bar.update(1)
    except (KeyboardInterrupt, BrokenProcessPool) as error:
        interrupted = True
        reason = "interrupted (Ctrl-C)" if isinstance(error, KeyboardInterrupt) else "worker died"
        store.mark_interrupted(experiment_id, f"{reason}; redone on resume")
    finally:
        bar.close()
        store.close()
    return ExperimentResult(
        folder,
        folder / STORE_NAME,
        total,
        skipped,
        counts["finished"],
        counts["failed"],
        interrupted,
        time.perf_counter() - started,
    )


def _dispatch(
    backend: str,
    tasks: Sequence[Task],
    workers: int | None,
    address: str | None,
    progress: bool = False,
) -> Iterator[str]:
    if not tasks:
        return iter(())
    if backend == "serial":  # one run at a time: a bar within each run too
        return (execute_run(*task, progress=progress) for task in tasks)
    if backend == "process":
        return _run_processes(tasks, workers or os.cpu_count() or 1)
    return _run_ray(tasks, address, workers)


def _run_processes(tasks: Sequence[Task], workers: int) -> Iterator[str]:
    """Spawned workers (safe on every platform); yield each run's status as it ends."""
    pool = ProcessPoolExecutor(min(workers, len(tasks)), mp_context=get_context("spawn"))
    futures: set[Future[str]] = set()
    try:
        futures = {pool.submit(execute_run, *task) for task in tasks}
        yield from _as_completed(futures, Future.result)
    finally:
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _as_completed(pending: set[Any], result: Callable[[Any], str]) -> Iterator[str]:
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for future in done:
            yield result(future)


def _run_ray(tasks: Sequence[Task], address: str | None, workers: int | None) -> Iterator[str]:
    """Ray tasks; ``address`` joins a running cluster, else a local one is started."""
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
    remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    pending = [remote.remote(*task) for task in tasks]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for reference in done:
                yield str(ray.get(reference))
    finally:
        for reference in pending:
            ray.cancel(reference, force=True)
        if started_here:
            ray.shutdown()
