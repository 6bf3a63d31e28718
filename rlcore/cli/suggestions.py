"""Mistyped names get a suggestion: commands, learners, and every choice an option offers.

Every unknown name is refused in one message that names it, suggests the closest known name
(:func:`difflib.get_close_matches`, as :func:`rlcore.experiments.registry.learner_spec` does
for the names an experiment file gives) and lists the known ones; click itself suggests
option names.

>>> unknown_name("learner", "q-learnin", ["q-learning", "sarsa"])
"unknown learner 'q-learnin' (did you mean 'q-learning'?); known learners: q-learning, sarsa"
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

import click

__all__ = ["SuggestingChoice", "SuggestingGroup", "did_you_mean", "unknown_name"]


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``known``, or ``""`` if none is close."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_name(noun: str, name: str, known: Iterable[str]) -> str:
    """The one message for an unknown ``name``: the suggestion, then every known name.

    Learners are "unknown learner", as the registry words it; commands "No such command",
    as click words its own names (options: "No such option").
    """
    names = list(known)
    start = "No such command" if noun == "command" else f"unknown {noun}"
    return f"{start} {name!r}{did_you_mean(name, names)}; known {noun}s: {', '.join(names)}"


class SuggestingGroup(click.Group):
    """A click group whose unknown subcommand gets a suggestion and the list of known ones.

    ``noun`` says what its subcommands are (``"command"``, ``"learner"``).
    """

    def __init__(self, *args: Any, noun: str = "command", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.noun = noun

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        """The subcommand ``args[0]`` names; an unknown one is a usage error with a hint."""
        name = args[0]
        if (
            not ctx.resilient_parsing
            and not name.startswith("-")
            and self.get_command(ctx, name) is None
        ):
            raise click.UsageError(unknown_name(self.noun, name, self.list_commands(ctx)), ctx)
        return super().resolve_command(ctx, args)


class SuggestingChoice(click.Choice):
    """``click.Choice`` whose refusal suggests the closest choice."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        """The choice ``value`` names; an unknown one fails with the closest choice."""
        if isinstance(value, str) and value not in self.choices:
            choices = [str(choice) for choice in self.choices]
            hint = did_you_mean(value, choices)
            self.fail(f"{value!r}{hint} is not one of: {', '.join(choices)}", param, ctx)
        return super().convert(value, param, ctx)
