"""Command-line flags generated from a config dataclass: one flag per field, its help text from the field's
``:param name:`` docstring entry, its default from the field. A field without a default is a required flag
(or a positional argument); booleans that default to False become ``--name``, those that default to True
``--no-name``; a tuple takes comma-separated values (``--seeds 0,1,2``). A field with
``metadata={"append": True}`` is a repeatable flag (``--set a=1 --set b=2``). ``--set KEY=VALUE``
overrides go through the same conversion (:func:`parse_override`). The config's own checks run when it is
built.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import types
import typing
from collections.abc import Callable
from typing import Any, TypeVar

from tpil.errors import TpilError

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """``{field: help}`` parsed from the ``:param a: ... :param b: ...`` entries of the docstrings of
    ``cls`` and its bases (a subclass's entry wins)."""
    out = {}
    for klass in reversed(cls.__mro__):
        doc = " ".join((klass.__dict__.get("__doc__") or "").split())
        parts = re.split(r":param (\w+):", doc)
        for i in range(1, len(parts) - 1, 2):
            text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: m.group(1).split(".")[-1], parts[i + 1])
            out[parts[i]] = text.replace("``", "").replace("%", "%%").strip()
    return out


def _base_type(hint: Any) -> tuple[Any, bool]:
    """(the annotation without ``| None``, optional?)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        return inner[0], True
    return hint, False


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _scalar(typ: Any, name: str) -> Callable[[str], Any]:
    """str -> value of a scalar field, with an error naming the flag. A union of scalars (``float | str``:
    a number or a word) takes the first type that converts the text."""
    if typing.get_origin(typ) in (typing.Union, types.UnionType):
        options = [_scalar(t, name) for t in typing.get_args(typ)]

        def first(text: str) -> Any:
            for conv in options[:-1]:
                try:
                    return conv(text)
                except TpilError:
                    continue
            return options[-1](text)

        return first

    def convert(text: str) -> Any:
        if typ is bool:
            low = text.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise TpilError(f"{flag(name)}: expected true or false, got {text!r}")
        try:
            return typ(text)
        except (TypeError, ValueError):
            raise TpilError(f"{flag(name)}: expected {getattr(typ, '__name__', typ)}, got {text!r}") from None

    return convert


def _converter(hint: Any, name: str) -> tuple[Callable[[str], Any] | None, bool]:
    """(str -> value, is a tuple) of a field; None for fields the CLI does not set (dicts)."""
    typ, _ = _base_type(hint)
    origin = typing.get_origin(typ)
    if origin is tuple:
        elem = _scalar(typing.get_args(typ)[0], name)
        return (lambda text: tuple(elem(x) for x in text.split(",") if x.strip())), True
    if origin is dict or typ is dict:
        return None, False
    return _scalar(typ, name), False


def add_config_args(
    parser: argparse.ArgumentParser,
    cls: type,
    positional: tuple[str, ...] = (),
    skip: tuple[str, ...] = (),
    required: tuple[str, ...] = (),
) -> None:
    """Add one argument per field of dataclass ``cls`` to ``parser`` (``required``: fields whose default
    the command line must not take silently)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    groups: dict[str, tuple[str, ...]] = getattr(cls, "HELP_GROUPS", {})  # --help's sections, in order
    sections = {title: parser.add_argument_group(title) for title in groups}
    where = {name: sections[title] for title, names in groups.items() for name in names}
    top = parser
    for f in dataclasses.fields(cls):
        conv, is_tuple = _converter(hints[f.name], f.name)
        if f.name in skip or conv is None:
            continue
        parser = where.get(f.name, top)  # type: ignore[assignment]
        typ, optional = _base_type(hints[f.name])
        help_text = f.metadata.get("help") or docs.get(f.name, "")  # a registry's text, else the docstring's
        has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        default = f.default if f.default is not dataclasses.MISSING else None
        if f.metadata.get("append"):  # a repeatable flag: --set a=1 --set b=2 -> ("a=1", "b=2")
            parser.add_argument(flag(f.name), dest=f.name, action="append", default=None,
                                metavar=f.metadata.get("metavar"), help=help_text)  # fmt: skip
        elif f.name in positional:
            if is_tuple:
                elem = _scalar(typing.get_args(typ)[0], f.name)
                parser.add_argument(f.name, type=_wrap(elem), nargs="+", help=help_text)
            else:
                parser.add_argument(f.name, type=_wrap(conv), help=help_text)
        elif typ is bool:
            if default:
                parser.add_argument(
                    flag(f"no_{f.name}"), dest=f.name, action="store_false", help=f"turn off: {help_text}"
                )
            else:
                parser.add_argument(flag(f.name), dest=f.name, action="store_true", help=help_text)
        elif not has_default or f.name in required:
            parser.add_argument(flag(f.name), dest=f.name, type=_wrap(conv), required=True, help=help_text)
        else:
            shown = "" if default is None and optional else f" (default {_show(default)})"
            parser.add_argument(
                flag(f.name), dest=f.name, type=_wrap(conv), default=default, help=help_text + shown
            )


def _show(value: Any) -> str:
    return ",".join(str(v) for v in value) if isinstance(value, tuple) else str(value)


def _wrap(conv: Callable[[str], Any]) -> Callable[[str], Any]:
    """argparse reports a ValueError/TypeError as a one-line usage error; TpilError becomes one."""

    def run(text: str) -> Any:
        try:
            return conv(text)
        except TpilError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    run.__name__ = "value"
    return run


def config_from_args(cls: type[T], ns: argparse.Namespace, **extra: Any) -> T:
    """Build ``cls`` from the parsed namespace (its fields only), plus ``extra`` fields."""
    values = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if hasattr(ns, f.name):
            v = getattr(ns, f.name)
            values[f.name] = tuple(v or ()) if f.metadata.get("append") else v
    return cls(**values, **extra)


def parse_override(cls: type, item: str, what: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` -> (key, value converted like the field's own flag). An unknown key is an error."""
    key, sep, text = item.partition("=")
    names = {f.name: f for f in dataclasses.fields(cls)}
    if not key or not sep:
        raise TpilError(f"{what}: expected KEY=VALUE, got {item!r}")
    if key not in names:
        raise TpilError(f"{what}: {key!r} is not a field of {cls.__name__}; known: {', '.join(names)}")
    conv, _ = _converter(typing.get_type_hints(cls)[key], key)
    if conv is None:
        try:
            return key, json.loads(text)
        except json.JSONDecodeError as e:
            raise TpilError(f"{what}: {key} expects JSON ({e.msg})") from None
    try:
        return key, conv(text)
    except TpilError as e:
        raise TpilError(f"{what}: {key}: {e}".replace(f"{flag(key)}: ", "")) from None
