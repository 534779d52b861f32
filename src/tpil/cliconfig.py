"""Command-line flags generated from a config dataclass: one flag per field, its help text from the field's
``:param name:`` docstring entry, its default from the field. Booleans that default to False become
``--name``, those that default to True ``--no-name``. The config's own checks run when it is built.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """``{field: help}`` parsed from the ``:param a: ... :param b: ...`` entries of ``cls``'s docstring."""
    doc = " ".join((cls.__doc__ or "").split())
    parts = re.split(r":param (\w+):", doc)
    out = {}
    for i in range(1, len(parts) - 1, 2):
        text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: m.group(1).split(".")[-1], parts[i + 1])
        out[parts[i]] = text.replace("``", "").replace("%", "%%").strip()
    return out


def _base_type(hint: Any) -> tuple[type, bool]:
    """(int | float | str | bool, optional?) of a field's annotation."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        return inner[0], True
    return hint, False


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_config_args(
    parser: argparse.ArgumentParser, cls: type, positional: tuple[str, ...] = (), skip: tuple[str, ...] = ()
) -> None:
    """Add one argument per field of dataclass ``cls`` to ``parser``."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        typ, optional = _base_type(hints[f.name])
        help_text = docs.get(f.name, "")
        default = f.default if f.default is not dataclasses.MISSING else None
        if f.name in positional:
            parser.add_argument(f.name, type=typ, help=help_text)
        elif typ is bool:
            if default:
                parser.add_argument(
                    flag(f"no_{f.name}"), dest=f.name, action="store_false", help=f"turn off: {help_text}"
                )
            else:
                parser.add_argument(flag(f.name), dest=f.name, action="store_true", help=help_text)
        else:
            shown = "" if default is None and optional else f" (default {default})"
            parser.add_argument(flag(f.name), dest=f.name, type=typ, default=default, help=help_text + shown)


def config_from_args(cls: type[T], ns: argparse.Namespace) -> T:
    """Build ``cls`` from the parsed namespace (fields only)."""
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    return cls(**{n: getattr(ns, n) for n in names if hasattr(ns, n)})
