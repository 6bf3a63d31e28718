"""``rlcore experiment [FILE.toml]``: run a grid (or the built-in suite) and write its report.

With no file it runs the built-in suite (the chapter's story in one run). The results store
and the report go to ``--out`` (default ``runs/<name>-<timestamp>``); running again with the
same ``--out`` resumes: finished runs are skipped, failed or killed ones redone. The command
ends with a table of each row's final figures, means over seeds with their 95% bootstrap
intervals (:mod:`rlcore.cli.summary`). ``--list-learners`` lists the learners a file may
name; ``--list-learners NAME`` one learner's keys, defaults and meanings.

Everything is checked before anything is written
(:func:`rlcore.experiments.preflight.check_experiment`): a bad file, backend or folder is one
``Error:`` line and leaves no folder behind.
"""

from __future__ import annotations

import sys
import textwrap
import time
from pathlib import Path

import click

from rlcore.cli.help_text import plain
from rlcore.cli.settings import default_text
from rlcore.cli.summary import experiment_summary
from rlcore.configuration import describe
from rlcore.experiments.experiment_file import (
    builtin_suite_text,
    parse_experiment,
    read_experiment_text,
)
from rlcore.experiments.preflight import MAX_RUNS, cells, check_experiment
from rlcore.experiments.registry import LEARNERS, learner_spec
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
        vector = " Trains on vector envs too (an env's num_envs)." if row.vector else ""
        click.echo("\n".join(textwrap.wrap(f"{name:22s} {row.kind:7s} {row.summary}{vector}",
                                            100, subsequent_indent=" " * 31)))
        settings = [
            f"{info.name}={default_text(info.default)}" for info in describe(row.config_type)
        ]
        if settings:
            text = ", ".join(settings)
            click.echo("\n".join(textwrap.wrap(text, 100, initial_indent="    ",
                                                subsequent_indent="    ")))
    click.echo("rlcore experiment --list-learners NAME: one learner's settings and their meaning")


def _describe_learner(name: str) -> None:
    """One learner's settings: key, default and docstring (the configuration's own)."""
    try:
        row = learner_spec(name)  # an unknown name: a suggestion and the known names
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    config = row.config_type
    click.echo(f"{name} ({row.kind}): {plain(row.summary)}")
    where = "experiment-file keys" + (
        f", and options of rlcore train {name}" if row.kind == "mdp" else ""
    )
    click.echo(f"settings of {config.__name__} ({where}):")
    infos = describe(config)
    if not infos:
        click.echo("  (none)")
        return
    keys = max(len("key"), *(len(info.name) for info in infos))
    defaults = max(len("default"), *(len(default_text(info.default)) for info in infos))
    indent = " " * (2 + keys + 2 + defaults + 2)
    click.echo(f"  {'key':{keys}}  {'default':{defaults}}  meaning")
    for info in infos:
        first = f"  {info.name:{keys}}  {default_text(info.default):{defaults}}  "
        meaning = plain(info.doc) or "-"
        if info.kind == "choice" and not all(choice in meaning for choice in info.choices):
            meaning += f" (one of: {', '.join(info.choices)})"
        lines = textwrap.wrap(meaning, max(40, 100 - len(indent))) or [""]
        click.echo(first + lines[0])
        for line in lines[1:]:
            click.echo(indent + line)


def _summarise(result: ExperimentResult) -> None:
    click.echo(
        f"{result.total} runs: {result.skipped} already finished, {result.finished} finished now, "
        f"{result.failed} failed, in {result.seconds:.1f} s"
    )
    click.echo(f"results store: {result.store}")


def _print_table(result: ExperimentResult) -> None:
    """The final figures of every row (:mod:`rlcore.cli.summary`), after a blank line."""
    click.echo("")
    for line in experiment_summary(result.store):
        click.echo(line)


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
@click.option(
    "--batch/--no-batch",
    default=True,
    show_default=True,
    help="Run the seeds of a tabular, DQN or REINFORCE cell in batches (the same results per "
    "seed, faster); --no-batch runs every seed alone.",
)
@click.option(
    "--list-learners",
    "list_learners",
    is_flag=False,
    flag_value="",
    default=None,
    metavar="[NAME]",
    help="List the learner names a file may use; with NAME, that learner's keys, defaults "
    "and meanings.",
)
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
    batch: bool,
    list_learners: str | None,
) -> None:
    """Run the grid in FILE (TOML), or the built-in suite when FILE is omitted."""
    if list_learners is not None:
        if list_learners:
            _describe_learner(list_learners)
        else:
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
            batch=batch,
        )
    except ValueError as error:  # ExperimentError, a store that is locked or not rlcore's
        raise click.ClickException(" ".join(str(error).split())) from None
    _finish(result, folder, report)


def _finish(result: ExperimentResult, folder: Path, report: bool) -> None:
    """Counts, report, the final figures, failures; exit 130 if interrupted, 1 if a run failed."""
    _summarise(result)
    if result.interrupted:
        _print_table(result)
        click.echo(f"stopped early; finished runs are kept. Resume with: --out {folder}", err=True)
        sys.exit(130)
    if report and result.skipped + result.finished == 0:
        click.echo("no report: no run has finished", err=True)
    elif report:
        from rlcore.experiments.report import write_report

        written = write_report(folder)
        click.echo(f"report: {written.html} ({len(written.figures)} figures)")
    _print_table(result)
    if result.failed:
        _report_failures(result, folder)
        sys.exit(1)
