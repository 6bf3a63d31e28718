"""Help texts as a terminal shows them: docstrings' reST markup turned into plain text.

Command docstrings and configuration fields' docstrings are written for the docs (``code``,
:func:`roles`); :func:`plain` drops that markup, and :func:`clean_help` applies it to a
command, its options and, for a group, every subcommand, so ``rlcore ... --help`` never
shows raw double backticks or roles.

>>> plain("Saved by ``rlcore train``; see :func:`~rlcore.cli.evaluate.load_learner`.")
'Saved by rlcore train; see load_learner.'
>>> plain("the library's ``ValueError`` s, :data:`rlcore.cli.COMMANDS`")
"the library's ValueErrors, rlcore.cli.COMMANDS"
"""

from __future__ import annotations

import re

import click

__all__ = ["clean_help", "plain"]

_PLURAL = r"(?P<plural> s\b)?"  # reST writes a plural as ``Name`` s
_ROLE = re.compile(
    r":[a-z]+(?::[a-z]+)?:`(?P<tilde>~?)(?P<target>[^`<]*?)(?:\s*<[^`>]*>)?`" + _PLURAL
)
_LITERAL = re.compile(r"``(?P<target>.+?)``" + _PLURAL, re.DOTALL)
_DEFAULT_ROLE = re.compile(r"(?<![`\w])`(?P<target>[^`\n]+)`(?![`\w])" + _PLURAL)


def _text(match: re.Match[str]) -> str:
    target = match.group("target").strip()
    if match.groupdict().get("tilde"):
        target = target.rsplit(".", 1)[-1]
    return target + ("s" if match.group("plural") else "")


def plain(text: str) -> str:
    """``text`` without reST roles (``:func:`x```), literals (````x````) or backquotes."""
    for pattern in (_ROLE, _LITERAL, _DEFAULT_ROLE):
        text = pattern.sub(_text, text)
    return text


def clean_help(command: click.Command) -> None:
    """Make the help texts of ``command``, its options and its subcommands plain, in place."""
    for attribute in ("help", "short_help", "epilog"):
        value = getattr(command, attribute, None)
        if isinstance(value, str):
            setattr(command, attribute, plain(value))
    for parameter in command.params:
        if isinstance(parameter, click.Option) and parameter.help:
            parameter.help = plain(parameter.help)
    if isinstance(command, click.Group):
        for subcommand in command.commands.values():
            clean_help(subcommand)
