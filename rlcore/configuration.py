"""Learner configurations: one frozen dataclass per learner, the one place its settings live.

Every learner declares its hyperparameters once, as a frozen dataclass next to it
(``QLearningConfig``, ``DQNConfig``, ...): each field has a type, a default and a one-line
docstring below it, and ``__post_init__`` checks the ranges (with :mod:`rlcore.validation`).
Everything else is derived from that class by the functions here:

- the learner's constructor keywords (:func:`build_config`: ``QLearning(env, gamma=0.9)``);
- the experiment files' keys and the registry's rows (:mod:`rlcore.experiments.registry`);
- the ``rlcore train NAME`` options, with each field's docstring as its help
  (:func:`describe`);
- the configuration inside a saved file (:func:`config_to_dict`, :func:`config_from_dict`).

Field types are kept to what a command line and a TOML file can say: ``bool``, ``int``,
``float``, ``str`` (``Literal[...]`` for a fixed set of choices), ``tuple[int, ...]``, any
of these ``| None``, and ``float | Schedule`` (a number or a schedule, written as text such
as ``"linear:1,0.05,10000"``; see :func:`rlcore.schedules.parse_schedule`).

>>> from rlcore.budget import Budget
>>> [(f.name, f.kind, f.optional, f.doc) for f in describe(Budget)][0]
('total_steps', 'int', True, 'Environment steps to run in this call (None: no step limit).')
>>> config_from_dict(Budget, {"episodes": 3})
Budget(total_steps=None, episodes=3)
>>> build_config(Budget, None, {"steps": 10}, "learn")
Traceback (most recent call last):
...
ValueError: learn has no setting 'steps' (its settings: total_steps, episodes)
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import textwrap
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from rlcore.schedules import SCHEDULE_TYPES, parse_schedule, schedule_text

__all__ = [
    "FieldInfo",
    "build_config",
    "config_from_dict",
    "config_to_dict",
    "describe",
    "field_docs",
]

Kind = Literal["bool", "int", "float", "str", "choice", "ints", "schedule"]


@dataclass(frozen=True)
class FieldInfo:
    """One setting of a configuration: what a command line or a file needs to know of it."""

    name: str
    """The field's name (``learning_rate``)."""
    kind: Kind
    """``bool``, ``int``, ``float``, ``str``, ``choice``, ``ints`` or ``schedule``."""
    default: Any
    """The default value."""
    doc: str
    """The field's docstring (the help text)."""
    optional: bool = False
    """Whether None is allowed."""
    choices: tuple[str, ...] = ()
    """The allowed values of a ``choice``."""


_DOCS: dict[type[Any], dict[str, str]] = {}
_FIELDS: dict[type[Any], tuple[FieldInfo, ...]] = {}


def field_docs(cls: type[Any]) -> dict[str, str]:
    """Each field's docstring: the string literal right below it in the class body."""
    if cls not in _DOCS:
        _DOCS[cls] = _read_docs(cls)
    return _DOCS[cls]


def _read_docs(cls: type[Any]) -> dict[str, str]:
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):  # no source (a frozen app): no help texts
        return {}
    body = ast.parse(source).body[0]
    docs: dict[str, str] = {}
    statements = body.body if isinstance(body, ast.ClassDef) else []
    for statement, following in itertools.pairwise(statements):
        if (
            isinstance(statement, ast.AnnAssign)
            and isinstance(statement.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[statement.target.id] = " ".join(following.value.value.split())
    return docs


def _kind(annotation: Any) -> tuple[Kind, bool, tuple[str, ...]]:
    """(kind, optional, choices) of a resolved field type."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        optional = len(members) < len(args)
        if any(member in SCHEDULE_TYPES for member in members):
            return "schedule", optional, ()
        if len(members) == 1:
            kind, _, choices = _kind(members[0])
            return kind, optional, choices
        if set(members) == {int, float}:
            return "float", optional, ()
        raise TypeError(f"unsupported configuration type {annotation!r}")
    if origin is Literal:
        return "choice", False, tuple(str(a) for a in args)
    if origin is tuple:
        return "ints", False, ()
    names: dict[Any, Kind] = {bool: "bool", int: "int", float: "float", str: "str"}
    if annotation in names:
        return names[annotation], False, ()
    raise TypeError(f"unsupported configuration type {annotation!r}")


def describe(cls: type[Any]) -> tuple[FieldInfo, ...]:
    """Every setting of configuration class ``cls``, in declaration order."""
    if cls not in _FIELDS:
        _FIELDS[cls] = _describe(cls)
    return _FIELDS[cls]


def _describe(cls: type[Any]) -> tuple[FieldInfo, ...]:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    described = []
    for item in dataclasses.fields(cls):
        kind, optional, choices = _kind(hints[item.name])
        default = item.default if item.default is not dataclasses.MISSING else None
        if item.default_factory is not dataclasses.MISSING:
            default = item.default_factory()
        described.append(
            FieldInfo(item.name, kind, default, docs.get(item.name, ""), optional, choices)
        )
    return tuple(described)


def _to_json(value: Any) -> Any:
    if isinstance(value, SCHEDULE_TYPES):
        return schedule_text(value)
    if isinstance(value, tuple):
        return [_to_json(item) for item in value]
    return value


def config_to_dict(config: Any) -> dict[str, Any]:
    """The configuration as JSON data: schedules as their text, tuples as lists."""
    return {item.name: _to_json(getattr(config, item.name)) for item in dataclasses.fields(config)}


def _from_json(info: FieldInfo, value: Any) -> Any:
    if info.kind == "schedule" and isinstance(value, str):
        return parse_schedule(value)
    if info.kind == "ints" and isinstance(value, list):
        return tuple(value)
    return value


def config_from_dict(cls: type[Any], data: Mapping[str, Any], *, owner: str = "") -> Any:
    """``cls`` from :func:`config_to_dict`'s data (or a TOML table); unknown keys refused."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{owner or cls.__name__}'s configuration must be a table; got {data!r}")
    known = {info.name: info for info in describe(cls)}
    unknown = [key for key in data if key not in known]
    if unknown:
        raise ValueError(
            f"{owner or cls.__name__} has no setting {unknown[0]!r} (its settings: "
            f"{', '.join(known)})"
        )
    return cls(**{key: _from_json(known[key], value) for key, value in data.items()})


def build_config(
    cls: type[Any], config: Any, overrides: Mapping[str, Any], owner: str
) -> Any:
    """A learner's configuration: ``config`` (or the defaults) with keyword ``overrides``.

    What every learner's constructor does with its keywords: ``QLearning(env, gamma=0.9)``
    is ``QLearning(env, config=QLearningConfig(gamma=0.9))``; an unknown keyword is refused
    naming the learner and its settings.
    """
    if config is not None and not isinstance(config, cls):
        raise ValueError(f"{owner}'s config must be a {cls.__name__}; got {config!r}")
    known = [item.name for item in dataclasses.fields(cls)]
    for key in overrides:
        if key not in known:
            raise ValueError(f"{owner} has no setting {key!r} (its settings: {', '.join(known)})")
    base = config if config is not None else cls()
    return dataclasses.replace(base, **overrides) if overrides else base
