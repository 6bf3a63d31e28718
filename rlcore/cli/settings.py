"""A learner's configuration dataclass as command-line options, and back.

One option per field (``learning_rate`` -> ``--learning-rate``), typed by the field, with
its default and its docstring, as plain text, as the help text
(:func:`rlcore.configuration.describe`):

- ``bool`` fields are ``--name/--no-name`` flags;
- ``int``, ``float`` and ``str`` fields take a value, and ``none`` where None is allowed;
- ``Literal`` fields take one of their choices (a mistyped one gets a suggestion);
- ``tuple[int, ...]`` fields take comma-separated integers (``--net-arch 256,256``);
- number-or-schedule fields take a number or a schedule (``--learning-rate 0.1``,
  ``--epsilon linear:1,0.05,10000``; see :func:`rlcore.schedules.parse_schedule`).

Values are checked by the configuration's own ``__post_init__``; a bad one is one
``Error:`` line naming it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import click
from click.core import ParameterSource

from rlcore.cli.help_text import plain
from rlcore.cli.suggestions import SuggestingChoice
from rlcore.configuration import FieldInfo, config_from_dict, describe
from rlcore.schedules import SCHEDULE_TYPES, parse_schedule, schedule_text

__all__ = ["config_from_options", "config_options", "default_text"]


class _Text(click.ParamType):
    """A value read by ``parse`` (a ValueError becomes click's one-line error)."""

    def __init__(self, name: str, parse: Any, optional: bool) -> None:
        self.name, self.parse, self.optional = name, parse, optional

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if not isinstance(value, str):
            return value
        if self.optional and value.lower() == "none":
            return None
        try:
            return self.parse(value)
        except ValueError as error:
            self.fail(f"{value!r}: {error}", param, ctx)


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise ValueError("expected comma-separated integers, e.g. 64,64") from None


def _schedule(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return parse_schedule(text)


_PARSERS: dict[str, tuple[str, Any]] = {
    "int": ("INTEGER", int),
    "float": ("FLOAT", float),
    "str": ("TEXT", str),
    "ints": ("INTS", _ints),
    "schedule": ("NUMBER|SCHEDULE", _schedule),
}


def default_text(value: Any) -> str:
    """A default as the command line writes it."""
    if value is None:
        return "none"
    if isinstance(value, SCHEDULE_TYPES):
        return schedule_text(value)
    if isinstance(value, tuple):
        return ",".join(str(item) for item in value)
    return str(value)


def _option(info: FieldInfo) -> click.Option:
    flag = "--" + info.name.replace("_", "-")
    help_text = plain(info.doc or info.name)
    if info.kind == "bool":
        return click.Option([f"{flag}/--no-{flag[2:]}", info.name], default=info.default,
                            show_default=True, help=help_text)
    if info.kind == "choice":
        kind: click.ParamType = SuggestingChoice(info.choices)
    else:
        name, parse = _PARSERS[info.kind]
        kind = _Text(name, parse, info.optional)
    return click.Option([flag, info.name], type=kind, default=default_text(info.default),
                        show_default=True, help=help_text)


def config_options(config_type: type[Any]) -> list[click.Option]:
    """One click option per field of ``config_type``."""
    return [_option(info) for info in describe(config_type)]


def config_from_options(
    config_type: type[Any], options: Mapping[str, Any], *, horizon: int | None = None
) -> Any:
    """The configuration the parsed ``options`` give (fields only; other options ignored).

    A ``horizon`` field left at its default is set to ``horizon`` (the run's step budget).
    """
    values = {info.name: options[info.name] for info in describe(config_type)}
    context = click.get_current_context(silent=True)
    given = (
        context is not None
        and context.get_parameter_source("horizon") not in (None, ParameterSource.DEFAULT)
    )
    if "horizon" in values and horizon is not None and not given:
        values["horizon"] = horizon
    return config_from_dict(config_type, values, owner=config_type.__name__)
