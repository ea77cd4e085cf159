"""Algorithm configs: field checks, ``--set FIELD=VALUE`` parsing, field docs, JSON round trip.

Every algorithm's settings are one frozen, keyword-only dataclass with a docstring under each
field. These helpers work on any such class, so the CLI, checkpoints and run folders treat every
algorithm the same way; they know no algorithm.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import typing
from collections.abc import Sequence
from typing import Any

from apprentice.errors import UserError


def check_fields(
    config: Any,
    *,
    positive: tuple[str, ...] = (),
    unit: tuple[str, ...] = (),
    nonnegative: tuple[str, ...] = (),
) -> None:
    """Raise a :class:`UserError` naming the first field outside its range."""
    name = type(config).__name__
    for f in positive:
        if not getattr(config, f) > 0:
            raise UserError(f"{name}.{f} must be positive, got {getattr(config, f)}")
    for f in unit:
        if not 0.0 <= getattr(config, f) <= 1.0:
            raise UserError(f"{name}.{f} must be in [0, 1], got {getattr(config, f)}")
    for f in nonnegative:
        if not getattr(config, f) >= 0:
            raise UserError(f"{name}.{f} must be >= 0, got {getattr(config, f)}")


def build_config(cls: type[Any], items: Sequence[str], prefix: str = "") -> Any:
    """``cls`` with the ``FIELD=VALUE`` items set (see :func:`parse_overrides`)."""
    try:
        return cls(**parse_overrides(cls, items, prefix))
    except TypeError as exc:
        raise UserError(f"--set {prefix}*: {exc}") from exc


def parse_overrides(
    config_class: type[Any], items: Sequence[str], prefix: str = ""
) -> dict[str, Any]:
    """``["field=value", ...]`` -> typed keyword arguments for ``config_class``.

    A field that is itself a config is set by a dotted name, ``bc.learning_rate=1e-4``; its
    keyword argument is then a whole config with that field changed (for an optional config
    that defaults to None, such as GAIL's ``bc``, one built from its defaults: setting a field
    switches it on). Such a field is also set whole: ``bc=default`` (its defaults) or, when it
    is optional, ``bc=none``. Items apply in order, so ``bc=none`` after a preset's ``bc.*``
    items switches the warm start off, and ``bc.epochs=3`` after it switches it on again.
    """
    hints = typing.get_type_hints(config_class)
    names = {f.name for f in dataclasses.fields(config_class)}
    out: dict[str, Any] = {}
    nested: dict[str, list[str]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        shown = prefix + item
        if not sep:
            raise UserError(f"--set {shown!r}: write FIELD=VALUE, e.g. --set learning_rate=3e-4")
        head, dot, rest = key.partition(".")
        if head not in names or (dot and _config_class(hints[head]) is None):
            raise UserError(
                f"--set {shown!r}: {config_class.__name__} has no field {key!r}; "
                f"fields: {', '.join(sorted(names))}"
            )
        if dot:
            nested.setdefault(head, []).append(f"{rest}={text}")
            out.pop(head, None)  # after bc=none: switched on again, from the defaults
        elif _config_class(hints[key]) is not None:
            nested.pop(key, None)  # the whole config replaces the fields set before it
            out[key] = _whole(hints[key], key, text.strip(), shown)
        else:
            out[key] = _convert(hints[key], text.strip(), shown)
    for head, sub in nested.items():
        sub_class = _config_class(hints[head])
        try:
            out[head] = sub_class(**parse_overrides(sub_class, sub, f"{prefix}{head}."))
        except TypeError as exc:
            raise UserError(f"--set {prefix}{head}.*: {exc}") from exc
    return out


def _config_class(hint: Any) -> Any:
    """The dataclass a field holds (``C`` or ``C | None``), else None."""
    if dataclasses.is_dataclass(hint):
        return hint
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if len(args) == 1 and dataclasses.is_dataclass(args[0]) else None


def _whole(hint: Any, key: str, text: str, item: str) -> Any:
    """A config field set whole: ``default`` (its defaults) or ``none`` (an optional one off)."""
    sub = _config_class(hint)
    optional = type(None) in typing.get_args(hint)
    if text.lower() == "default":
        return sub()
    if optional and text.lower() in ("none", "null"):
        return None
    raise UserError(
        f"--set {item!r}: {key} is a {sub.__name__}: give {key}=default"
        + (f", {key}=none" if optional else "")
        + f" or its fields, {key}.FIELD=VALUE"
    )


def _convert(hint: Any, text: str, item: str) -> Any:
    args = typing.get_args(hint)
    if type(None) in args:  # an optional field: "none" for None, else its other type
        if text.lower() in ("none", "null"):
            return None
        rest = [a for a in args if a is not type(None)]
        return _convert(rest[0] if len(rest) == 1 else str, text, item)
    try:
        if hint is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
        if hint is int:
            return int(float(text)) if "e" in text.lower() else int(text)
        if hint is float:
            return float(text)
        if typing.get_origin(hint) is tuple:
            kind = args[0] if args and args[0] in (int, float, str) else int
            return tuple(kind(v) for v in text.replace(",", " ").split())
        return text
    except ValueError:
        raise UserError(
            f"--set {item!r}: {text!r} is not a valid {getattr(hint, '__name__', hint)}"
        ) from None


def describe_fields(cls: type[Any], prefix: str = "") -> list[tuple[str, str, str]]:
    """``(field, default, help)`` per field of config class ``cls``; nested configs dotted.

    The help is the docstring written under the field in the class body.
    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            tree = ast.parse(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in itertools.pairwise(body):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
            ):
                docs[node.target.id] = " ".join(str(nxt.value.value).split())
    default = cls()
    out: list[tuple[str, str, str]] = []
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            out += describe_fields(type(value), f"{prefix}{f.name}.")
        else:
            out.append((prefix + f.name, repr(value), docs.get(f.name, "")))
    return out


def config_from_json(cls: type[Any], data: dict[str, Any]) -> Any:
    """Rebuild a config dataclass from :func:`dataclasses.asdict` output (lists back to tuples)."""
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise UserError(f"{cls.__name__}: unknown fields {unknown}; known: {sorted(known)}")
    default, hints = cls(), typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        current = getattr(default, key)
        sub = _config_class(hints[key])
        if isinstance(value, dict) and sub is not None:
            kwargs[key] = config_from_json(sub, value)
        elif isinstance(value, list) and isinstance(current, tuple):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    return cls(**kwargs)
