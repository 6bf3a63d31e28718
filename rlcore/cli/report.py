"""``rlcore report EXPERIMENT_DIR``: figures and a self-contained report.html from the store."""

from __future__ import annotations

from pathlib import Path

import click

from rlcore.evaluation.report import write_report
from rlcore.evaluation.store import STORE_NAME, ResultsStore, export_tensorboard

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
def report(folder: Path, out: Path | None, csv_export: bool, tensorboard: bool) -> None:
    """Write report.html and PNG figures for the experiment in FOLDER."""
    if not (folder / STORE_NAME).exists():
        raise click.ClickException(f"{folder} has no results store ({STORE_NAME})")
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
