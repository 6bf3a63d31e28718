"""``rlcore experiment [FILE.toml]``: run a grid (or the built-in suite) and write its report.

With no file it runs the built-in suite (the chapter's story in one run). The results store
and the report go to ``--out`` (default ``runs/<name>-<timestamp>``); running again with the
same ``--out`` resumes: finished runs are skipped, failed or killed ones redone.

Everything is checked before anything is written
(:func:`rlcore.experiments.preflight.check_experiment`): a bad file, backend or folder is one
``Error:`` line and leaves no folder behind.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from rlcore.cli.settings import default_text
from rlcore.configuration import describe
from rlcore.experiments.experiment_file import (
    builtin_suite_text,
    parse_experiment,
    read_experiment_text,
)
from rlcore.experiments.preflight import MAX_RUNS, cells, check_experiment
from rlcore.experiments.registry import LEARNERS
from rlcore.experiments.runner import BACKENDS, ExperimentResult, run_experiment
from rlcore.experiments.spec import Experiment, ExperimentError
from rlcore.experiments.store import ResultsStore
from rlcore.experiments.threads import use_torch_threads

__all__ = ["experiment"]


def _load(file: Path | None) -> tuple[Experiment, str]:
    """The parsed experiment and its text; a ClickException (one line) if it is invalid."""
    try:
        if file is None:
            text, source = builtin_suite_text(), "rlcore/experiments/builtin.toml"
        else:
            text, source = read_experiment_text(file), str(file)
        return parse_experiment(text, source=source), text
    except ExperimentError as error:
        raise click.ClickException(str(error)) from None


def _print_cells(spec: Experiment, total: int) -> None:
    """One line per grid cell with its number of seeds, then the total: no run is made."""
    for grid, env, entry in cells(spec):
        seeds = f"{grid.seeds} seed" + ("" if grid.seeds == 1 else "s")
        click.echo(f"{grid.name}/{env.label}/{entry.label}: {seeds}")
    click.echo(f"{total} runs in {len(spec.grids)} grids")


def _report_failures(result: ExperimentResult, folder: Path) -> None:
    """How many runs failed, the first one's key and error line, and where to see the rest."""
    with ResultsStore(result.store) as store:
        failed = [run for run in store.runs() if run["status"] == "failed"]
    first = ""
    if failed:
        lines = str(failed[0]["error"] or "no error recorded").strip().splitlines() or [""]
        first = f"; the first, {failed[0]['key']}: {lines[0]}"
    click.echo(f"{result.failed} runs failed{first}", err=True)
    click.echo(
        f"see every error: rlcore report {folder} --errors; "
        f"run again with --out {folder} to retry the failed runs",
        err=True,
    )


def _has_deep_learners(spec: Experiment) -> bool:
    return any(
        LEARNERS[entry.name].extra == "deep" for grid in spec.grids for entry in grid.learners
    )


def _list_learners() -> None:
    """Each learner's name, kind and summary, then its settings and their defaults."""
    for name, row in LEARNERS.items():
        click.echo(f"{name:22s} {row.kind:7s} {row.summary}")
        settings = [
            f"{info.name}={default_text(info.default)}" for info in describe(row.config_type)
        ]
        if settings:
            click.echo("    " + ", ".join(settings))


def _summarise(result: ExperimentResult) -> None:
    click.echo(
        f"{result.total} runs: {result.skipped} already finished, {result.finished} finished now, "
        f"{result.failed} failed, in {result.seconds:.1f} s"
    )
    click.echo(f"results store: {result.store}")


@click.command()
@click.argument("file", required=False, type=click.Path(path_type=Path))
@click.option(
    "--backend",
    type=click.Choice(BACKENDS),
    default="process",
    show_default=True,
    help="Where runs execute: this process, local worker processes, or Ray.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes (default: one per core); Ray: CPUs of a local cluster.",
)
@click.option("--address", default=None, help="Ray cluster to join (with --backend ray).")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Experiment folder (default runs/<name>-<timestamp>); reuse it to resume.",
)
@click.option(
    "--report/--no-report",
    default=True,
    show_default=True,
    help="Write report.html and the figures when the runs are done.",
)
@click.option("--progress/--no-progress", default=True, show_default=True)
@click.option(
    "--dry-run",
    is_flag=True,
    help="Check everything (envs, learners, size, backend, folder), list the cells; run nothing.",
)
@click.option(
    "--allow-large",
    is_flag=True,
    help=f"Accept more than {MAX_RUNS:,} runs (cells x seeds).",
)
@click.option(
    "--threads",
    type=click.IntRange(min=1),
    default=None,
    help="Torch threads per run for deep learners (default 1 per worker, unless "
    "OMP_NUM_THREADS or RLCORE_TORCH_THREADS is set).",
)
@click.option("--list-learners", is_flag=True, help="List the learner names a file may use.")
def experiment(
    file: Path | None,
    backend: str,
    workers: int | None,
    address: str | None,
    out: Path | None,
    report: bool,
    progress: bool,
    dry_run: bool,
    allow_large: bool,
    threads: int | None,
    list_learners: bool,
) -> None:
    """Run the grid in FILE (TOML), or the built-in suite when FILE is omitted."""
    if list_learners:
        _list_learners()
        return
    if address is not None and backend != "ray":
        raise click.ClickException("--address needs --backend ray")
    spec, text = _load(file)
    folder = out or Path("runs") / f"{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    try:  # everything, before the store (or anything else) is created
        total = check_experiment(
            spec, backend=backend, folder=folder, max_runs=None if allow_large else MAX_RUNS
        )
    except ExperimentError as error:
        raise click.ClickException(str(error)) from None
    if dry_run:
        _print_cells(spec, total)
        return
    click.echo(f"experiment {spec.name!r}: {total} runs, backend {backend}, folder {folder}")
    if backend == "serial" and _has_deep_learners(spec):
        use_torch_threads(threads)  # the runs execute in this process
    try:
        result = run_experiment(
            spec,
            folder,
            backend=backend,
            workers=workers,
            address=address,
            progress=progress,
            source_text=text,
            check=False,  # checked above, with the folder and the size the user confirmed
            threads=threads,
        )
    except ValueError as error:  # ExperimentError, a store that is locked or not rlcore's
        raise click.ClickException(" ".join(str(error).split())) from None
    _finish(result, folder, report)


def _finish(result: ExperimentResult, folder: Path, report: bool) -> None:
    """Summary, report, failures; exit 130 when interrupted, 1 when a run failed."""
    _summarise(result)
    if result.interrupted:
        click.echo(f"stopped early; finished runs are kept. Resume with: --out {folder}", err=True)
        sys.exit(130)
    if report and result.skipped + result.finished == 0:
        click.echo("no report: no run has finished", err=True)
    elif report:
        from rlcore.experiments.report import write_report

        written = write_report(folder)
        click.echo(f"report: {written.html} ({len(written.figures)} figures)")
    if result.failed:
        _report_failures(result, folder)
        sys.exit(1)
