"""A griffe extension: the Sphinx roles of apprentice's docstrings as cross-references.

The docstrings are Google-style, with Sphinx's roles for names (``:class:`~apprentice.rl.Learner```,
``:func:`collect```) and reST's ``::`` before a literal block. mkdocstrings reads Markdown, where
the roles would show as text; this turns each into an optional cross-reference (a link where the
target is rendered in the reference, its name in code elsewhere, never a warning) and ``::`` into
``:``. The source keeps its roles, which editors and ``help()`` read as they are.
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, Module, Object

ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|obj|exc):`(?P<tilde>~?)(?P<target>[^`]+)`")
LIST_ITEM = re.compile(r"^(\s*)([*+-]|\d+\.)\s")


def _resolve(obj: Object, name: str) -> str:
    """The full path ``name`` stands for in ``obj``'s scope, or ``name`` when it resolves nowhere."""
    if name.startswith("apprentice."):
        return name
    head, _, rest = name.partition(".")
    try:  # in obj's scope, then its parents' (its class's members, its module's imports)
        path = obj.resolve(head)
    except Exception:  # griffe's NameResolutionError, or an alias it cannot follow
        return name
    return f"{path}.{rest}" if rest else path


def convert(text: str, obj: Object) -> str:
    """``text`` with its roles as optional cross-references and ``::`` as ``:``."""

    def replace(match: re.Match[str]) -> str:
        target = match["target"].strip().removesuffix("()")
        title = target.rsplit(".", 1)[-1] if match["tilde"] else target
        identifier = _resolve(obj, target)
        return f'<autoref identifier="{identifier}" optional><code>{title}</code></autoref>'

    return literal_blocks(ROLE.sub(replace, text))


def literal_blocks(text: str) -> str:
    """Turn reST's ``paragraph::`` and its indented block into ``paragraph:`` and a fence.

    The fence is indented as Markdown nests it: four spaces in from a list item's marker, at the
    paragraph's own indentation otherwise.
    """
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        i += 1
        if not line.rstrip().endswith("::") or not line.strip().rstrip(":"):
            out.append(line)
            continue
        out.append(line.rstrip()[:-1])
        item = LIST_ITEM.match(line)
        text_indent = item.end() if item else _indent(line)  # where the paragraph's text starts
        fence = " " * (_indent(line) + 4 if item else _indent(line))
        block: list[str] = []
        while i < len(lines) and (not lines[i].strip() or _indent(lines[i]) > text_indent):
            block.append(lines[i])
            i += 1
        body = "\n".join(block).strip("\n").split("\n")
        if not body[0].strip():
            continue
        strip = min(_indent(b) for b in body if b.strip())
        out += ["", f"{fence}```text", *(f"{fence}{b[strip:]}" if b.strip() else "" for b in body)]
        out += [f"{fence}```", ""]
    return "\n".join(out)


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


class SphinxRoles(Extension):
    """Converts the docstrings of a loaded package (see the module docstring)."""

    def on_package(self, *, pkg: Module, **kwargs: Any) -> None:
        """Rewrite every docstring of ``pkg`` once the whole package is loaded."""
        _walk(pkg)


def _walk(obj: Object) -> None:
    if obj.docstring is not None:
        obj.docstring.value = convert(obj.docstring.value, obj)
    for member in obj.members.values():
        if not member.is_alias:
            _walk(member)  # type: ignore[arg-type]
