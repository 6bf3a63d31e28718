"""``rlcore bench [NAME]``: run a benchmark from the source checkout's bench/ folder."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import click

__all__ = ["bench", "benchmark_folder"]


def benchmark_folder() -> Path:
    """The bench/ folder beside the installed package (present in a source checkout)."""
    return Path(__file__).resolve().parents[2] / "bench"


def _available(folder: Path) -> dict[str, Path]:
    return {
        path.stem.removeprefix("bench_").replace("_", "-"): path
        for path in sorted(folder.glob("bench_*.py"))
    }


@click.command(context_settings={"ignore_unknown_options": True})
@click.argument("name", required=False)
@click.argument("arguments", nargs=-1, type=click.UNPROCESSED)
def bench(name: str | None, arguments: tuple[str, ...]) -> None:
    """Run benchmark NAME side by side with its peer library (no NAME: list them).

    Extra ARGUMENTS go to the benchmark, e.g. ``rlcore bench value-iteration --quick``.
    Benchmarks need the bench extra and a quiet machine.
    """
    folder = benchmark_folder()
    if not folder.is_dir():
        raise click.UsageError(
            f"no bench/ folder at {folder}: benchmarks ship with the source repository"
        )
    available = _available(folder)
    if name is None:
        click.echo("benchmarks: " + ", ".join(available))
        return
    if name not in available:
        raise click.BadParameter(
            f"unknown benchmark {name!r}; known: {', '.join(available)}", param_hint="NAME"
        )
    completed = subprocess.run([sys.executable, str(available[name]), *arguments], check=False)
    sys.exit(completed.returncode)
