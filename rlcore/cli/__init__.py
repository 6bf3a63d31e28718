"""The ``rlcore`` command line: one click group, one module per command.

Each command module defines a ``click.Command``; :data:`COMMANDS` lists them, so adding a
command adds one import and one row.
"""

from __future__ import annotations

import click

from rlcore.cli.bandit import bandit
from rlcore.cli.bench import bench
from rlcore.cli.evaluate import evaluate
from rlcore.cli.experiment import experiment
from rlcore.cli.report import report
from rlcore.cli.solve import solve
from rlcore.cli.train import train

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[click.Command, ...] = (solve, train, evaluate, bandit, experiment, report, bench)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rlcore")
def main() -> None:
    """rlcore: reinforcement learning from exact MDP solvers to bandits."""


for _command in COMMANDS:
    main.add_command(_command)
