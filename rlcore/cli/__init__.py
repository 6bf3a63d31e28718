"""The ``rlcore`` command line: one click group, one module per command.

Each command module defines a ``click.Command``; :data:`COMMANDS` lists them, so adding a
command adds one import and one row. Help texts are shown as plain text (the docstrings'
reST markup removed, :mod:`rlcore.cli.help_text`), and a mistyped command, learner or
choice gets a suggestion (:mod:`rlcore.cli.suggestions`).

A user's mistake (a bad value, file, folder or env keyword argument; a size that cannot fit
in memory) is printed as one line, ``Error: ...``, naming the value, with a non-zero exit
status and no traceback: the group turns click's usage errors and the library's
``ValueError`` s and ``OSError`` s into that line. ``RLCORE_TRACEBACK=1`` shows the
traceback instead, for bug reports.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import click

from rlcore.cli.bandit import bandit
from rlcore.cli.bench import bench
from rlcore.cli.evaluate import evaluate
from rlcore.cli.experiment import experiment
from rlcore.cli.help_text import clean_help
from rlcore.cli.play import play
from rlcore.cli.report import report
from rlcore.cli.solve import solve
from rlcore.cli.suggestions import SuggestingGroup
from rlcore.cli.train import train

__all__ = ["COMMANDS", "USER_ERRORS", "main"]

COMMANDS: tuple[click.Command, ...] = (
    solve, train, evaluate, play, bandit, experiment, report, bench
)

#: Exceptions that report a user's mistake (the library's convention: the message names it).
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, MemoryError, ArithmeticError)


def _fail(message: str, code: int = 1) -> NoReturn:
    click.echo(f"Error: {' '.join(message.split())}", err=True)
    sys.exit(code)


class _Commands(SuggestingGroup):
    """The group, with every user error printed as one ``Error:`` line."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        if not standalone_mode or os.environ.get("RLCORE_TRACEBACK"):
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            result = super().main(args, prog_name, complete_var, False, **extra)
        except click.UsageError as error:
            hint = f" (see '{error.ctx.command_path} --help')" if error.ctx is not None else ""
            _fail(error.format_message() + hint, error.exit_code)
        except click.ClickException as error:
            _fail(error.format_message(), error.exit_code)
        except click.Abort:
            _fail("aborted", 1)
        except KeyboardInterrupt:
            _fail("interrupted (Ctrl-C)", 130)
        except USER_ERRORS as error:
            _fail(str(error) or type(error).__name__)
        sys.exit(result if isinstance(result, int) else 0)


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rlcore")
def main() -> None:
    """rlcore: reinforcement learning from exact MDP solvers to bandits."""


for _command in COMMANDS:
    main.add_command(_command)
clean_help(main)
