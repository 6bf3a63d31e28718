"""``rlcore experiment [FILE.toml]``: run a grid (or the built-in suite) and write its report.

With no file it runs the built-in suite (the chapter's story in one run). The results store
and the report go to ``--out`` (default ``runs/<name>-<timestamp>``); running again with the
same ``--out`` resumes: finished runs are skipped, failed or killed ones redone.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from rlcore.evaluation.experiment import Experiment, ExperimentError, expand_runs
from rlcore.evaluation.experiment_file import builtin_suite_text, parse_experiment
from rlcore.evaluation.registry import LEARNERS
from rlcore.evaluation.runner import BACKENDS, ExperimentResult, run_experiment

__all__ = ["experiment"]


def _load(file: Path | None) -> tuple[Experiment, str]:
    if file is None:
        text, source = builtin_suite_text(), "rlcore/experiments/builtin.toml"
    else:
        try:
            text, source = file.read_text(encoding="utf-8"), str(file)
        except OSError as error:
            raise click.BadParameter(f"cannot read {file}: {error}", param_hint="FILE") from None
    try:
        return parse_experiment(text, source=source), text
    except ExperimentError as error:
        raise click.ClickException(str(error)) from None


def _list_learners() -> None:
    for name, row in LEARNERS.items():
        click.echo(f"{name:22s} {row.kind:7s} {row.summary}")


def _summarise(result: ExperimentResult) -> None:
    click.echo(
        f"{result.total} runs: {result.skipped} already finished, {result.finished} finished now, "
        f"{result.failed} failed, in {result.seconds:.1f} s"
    )
    click.echo(f"results store: {result.store}")


@click.command()
@click.argument("file", required=False, type=click.Path(dir_okay=False, path_type=Path))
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
    type=click.Path(file_okay=False, path_type=Path),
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
@click.option("--dry-run", is_flag=True, help="Validate the file and list the runs; run nothing.")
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
    list_learners: bool,
) -> None:
    """Run the grid in FILE (TOML), or the built-in suite when FILE is omitted."""
    if list_learners:
        _list_learners()
        return
    if address is not None and backend != "ray":
        raise click.UsageError("--address needs --backend ray")
    spec, text = _load(file)
    runs = expand_runs(spec)
    if dry_run:
        for run in runs:
            click.echo(run.key)
        click.echo(f"{len(runs)} runs in {len(spec.grids)} grids")
        return
    folder = out or Path("runs") / f"{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    click.echo(f"experiment {spec.name!r}: {len(runs)} runs, backend {backend}, folder {folder}")
    result = run_experiment(
        spec,
        folder,
        backend=backend,
        workers=workers,
        address=address,
        progress=progress,
        source_text=text,
    )
    _summarise(result)
    if result.interrupted:
        click.echo(f"stopped early; finished runs are kept. Resume with: --out {folder}", err=True)
        sys.exit(130)
    if report:
        from rlcore.evaluation.report import write_report

        written = write_report(folder)
        click.echo(f"report: {written.html} ({len(written.figures)} figures)")
    if result.failed:
        click.echo(
            f"{result.failed} runs failed; run again with --out {folder} to retry them", err=True
        )
        sys.exit(1)
