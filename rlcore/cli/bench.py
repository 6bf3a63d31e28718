"""``rlcore bench [NAME]``: run a benchmark from the source checkout's bench/ folder."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import click

__all__ = ["bench", "benchmark_folder", "missing_modules"]

#: What installs the peer libraries the benchmarks import.
BENCH_EXTRA = "pip install -c constraints.txt -e '.[bench]'"


def benchmark_folder() -> Path:
    """The bench/ folder beside the installed package (present in a source checkout)."""
    return Path(__file__).resolve().parents[2] / "bench"


def _available(folder: Path) -> dict[str, Path]:
    return {
        path.stem.removeprefix("bench_").replace("_", "-"): path
        for path in sorted(folder.glob("bench_*.py"))
    }


def missing_modules(script: Path) -> list[str]:
    """The modules ``script`` imports at its top level that are not installed.

    Read from the script's source (nothing in it runs); modules of the script's own folder
    (``common``) count as present, and imports inside ``try`` blocks as optional.
    """
    tree = ast.parse(script.read_text(encoding="utf-8"), filename=str(script))
    names = []
    for node in tree.body:
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.append(node.module)
    missing = []
    for top in dict.fromkeys(name.partition(".")[0] for name in names):
        if (script.parent / f"{top}.py").is_file():
            continue
        try:
            found = importlib.util.find_spec(top) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(top)
    return missing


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
    missing = missing_modules(available[name])
    if missing:
        raise click.ClickException(
            f"benchmark {name} needs {', '.join(missing)} (not installed): {BENCH_EXTRA}"
        )
    completed = subprocess.run([sys.executable, str(available[name]), *arguments], check=False)
    sys.exit(completed.returncode)
