"""A Griffe extension for the API reference (mkdocs.yml): rlcore's docstrings as Markdown.

rlcore's docstrings are Google style, written for Sphinx and doctest more than for Markdown;
this extension adapts what mkdocstrings would otherwise show badly:

- doctests written straight into the text (``>>> x``), not under an ``Examples:`` heading:
  Markdown would show them as nested block quotes. Each such block (up to the next blank
  line) is put in a ``pycon`` code fence, its doctest flags dropped;
- attributes documented by a ``#:`` comment above them (Sphinx's form), which Griffe does
  not read: the comment becomes the attribute's docstring;
- special methods that are no part of the API (a dataclass's ``__post_init__`` checks, a
  ``__repr__``) are left out of the reference (the ``public`` filter of mkdocs.yml, which
  keeps a module's ``__all__``, would show every special method a class defines);
- Sphinx roles (``:func:`name```, ``:class:`~pkg.mod.Name```): each becomes inline code
  that links to the object's entry where the API reference shows it, and stays plain code
  where it does not (an optional cross-reference, which never warns).

Only the text Griffe hands to mkdocstrings changes; the source, and the doctests that pytest
runs, are untouched.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(func|meth|class|mod|attr|data|obj|exc|const):`([^`]+)`")
_TITLED = re.compile(r"^(?P<title>.+?)\s*<(?P<target>[^<>]+)>$")
_DOCTEST_FLAGS = re.compile(r"\s*#\s*doctest:.*$")
_FENCE = re.compile(r"^\s*(```|~~~)")
_NOT_API = frozenset({"__post_init__", "__repr__"})


def fence_doctests(text: str) -> str:
    """Put every doctest block outside a code fence into a ``pycon`` fence.

    A block starts at a line whose text starts with ``>>>`` and ends at the next blank line
    (as doctest reads it); the fence takes the block's indentation, so a block inside an
    ``Args:`` or ``Returns:`` entry stays inside it.
    """
    out: list[str] = []
    in_fence = in_doctest = False
    indent = ""
    for line in text.split("\n"):
        if in_doctest and not line.strip():
            out.append(f"{indent}```")
            in_doctest = False
        if in_doctest:
            out.append(_DOCTEST_FLAGS.sub("", line))
            continue
        if _FENCE.match(line):
            in_fence = not in_fence
        elif not in_fence and line.lstrip().startswith(">>>"):
            indent = line[: len(line) - len(line.lstrip())]
            out.append(f"{indent}```pycon")
            out.append(_DOCTEST_FLAGS.sub("", line))
            in_doctest = True
            continue
        out.append(line)
    if in_doctest:
        out.append(f"{indent}```")
    return "\n".join(out)


def _resolve(target: str, obj: griffe.Object | griffe.Alias) -> str | None:
    """The full path of a role's target, looked up as Sphinx would: absolute, then outward."""
    modules = obj.modules_collection
    scopes: list[str] = []  # innermost first, as Sphinx looks names up
    scope: griffe.Object | griffe.Alias | None = obj
    while scope is not None:
        scopes.append(scope.path + ".")
        scope = scope.parent
    for prefix in [*scopes, ""]:
        path = prefix + target.lstrip(".")
        try:
            modules.get_member(path)
        except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            continue
        return path
    return None


def link_roles(text: str, obj: griffe.Object | griffe.Alias) -> str:
    """Turn Sphinx roles into inline code, with an optional cross-reference where resolvable."""

    def replace(match: re.Match[str]) -> str:
        kind, body = match.group(1), match.group(2).strip()
        titled = _TITLED.match(body)
        title, target = (titled["title"], titled["target"]) if titled else (None, body)
        short = target.startswith("~")
        target = target.lstrip("~")
        if title is None:
            title = target.rsplit(".", 1)[-1] if short else target
            if kind in ("func", "meth"):
                title += "()"
        code = f"<code>{html.escape(title)}</code>"
        path = _resolve(target, obj)
        if path is None:
            return code
        return f'<autoref identifier="{html.escape(path)}" optional>{code}</autoref>'

    return _ROLE.sub(replace, text)


def comment_docstring(attr: griffe.Object) -> str | None:
    """The ``#:`` comment lines right above an attribute's assignment, or None."""
    if attr.lineno is None:
        return None
    lines = attr.module.lines
    comment: list[str] = []
    index = attr.lineno - 2  # the line above the assignment, 0-based
    while index >= 0 and lines[index].lstrip().startswith("#:"):
        comment.insert(0, lines[index].lstrip()[2:].strip())
        index -= 1
    return "\n".join(comment) or None


class MarkdownDocstrings(griffe.Extension):
    """Rewrite every docstring of the loaded package once, after the whole package is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Rewrite the docstrings of every object in ``pkg`` (aliases keep their targets')."""
        pending: list[griffe.Object] = [pkg]
        while pending:
            obj = pending.pop()
            if obj.is_class:
                for name in _NOT_API & obj.members.keys():
                    obj.del_member(name)
            if obj.docstring is None and obj.is_attribute:
                text = comment_docstring(obj)
                if text is not None:
                    obj.docstring = griffe.Docstring(text, parent=obj)
            if obj.docstring is not None:
                obj.docstring.value = link_roles(fence_doctests(obj.docstring.value), obj)
            pending.extend(member for member in obj.members.values() if not member.is_alias)
