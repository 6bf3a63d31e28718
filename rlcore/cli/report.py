"""``rlcore report EXPERIMENT_DIR``: figures and a self-contained report.html from the store.

``--errors`` instead prints each failed run's key and full error text, and writes nothing.
"""

from __future__ import annotations

from pathlib import Path

import click

from rlcore.experiments.store import STORE_NAME, ResultsStore, export_tensorboard

__all__ = ["report"]


@click.command()
@click.argument("folder", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Where to write the report (default: the experiment folder).",
)
@click.option(
    "--csv",
    "csv_export",
    is_flag=True,
    help="Also export runs.csv, metrics.csv and SB3-style monitor files to OUT/csv.",
)
@click.option(
    "--tensorboard",
    is_flag=True,
    help="Also export TensorBoard event files to OUT/tensorboard (needs tensorboard).",
)
@click.option(
    "--errors",
    is_flag=True,
    help="Print each failed run's key and error text instead; write nothing.",
)
def report(
    folder: Path, out: Path | None, csv_export: bool, tensorboard: bool, errors: bool
) -> None:
    """Write report.html and PNG figures for the experiment in FOLDER."""
    if not (folder / STORE_NAME).exists():
        raise click.ClickException(f"{folder} has no results store ({STORE_NAME})")
    if errors:
        if out is not None or csv_export or tensorboard:
            raise click.ClickException("--errors writes nothing: drop --out, --csv, --tensorboard")
        _print_errors(folder)
        return
    from rlcore.experiments.report import write_report  # matplotlib: only when drawing

    target = out or folder
    written = write_report(folder, out=target)
    click.echo(f"report: {written.html} ({len(written.figures)} figures)")
    if csv_export or tensorboard:
        with ResultsStore(folder / STORE_NAME) as store:
            if csv_export:
                files = store.export_csv(target / "csv")
                click.echo(f"csv: {target / 'csv'} ({len(files)} files)")
            if tensorboard:
                try:
                    runs = export_tensorboard(store, target / "tensorboard")
                except RuntimeError as error:
                    raise click.ClickException(str(error)) from None
                click.echo(f"tensorboard: {target / 'tensorboard'} ({len(runs)} runs)")


def _print_errors(folder: Path) -> None:
    """Each failed run's key, then its error text indented; then how many failed."""
    try:
        with ResultsStore(folder / STORE_NAME) as store:
            failed = [run for run in store.runs() if run["status"] == "failed"]
    except ValueError as error:  # a store that is not rlcore's, or is corrupt
        raise click.ClickException(" ".join(str(error).split())) from None
    for run in failed:
        click.echo(run["key"])
        for line in str(run["error"] or "no error recorded").splitlines():
            click.echo(f"    {line}")
    click.echo(f"{len(failed)} failed runs in {folder}")
