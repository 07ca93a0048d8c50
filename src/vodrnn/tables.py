"""Typed configuration tables: a dict read from TOML checked against a dataclass before any work.

:func:`from_table` builds a frozen dataclass from one table.  It rejects unknown keys
(with the closest known one as a suggestion: ``epoch`` -> "did you mean 'epochs'?"),
values of the wrong type (``epochs = "many"``, ``correctors = "affine"`` where a list
belongs) and, through the dataclass's own ``__post_init__`` checks, impossible values
(negative epochs).  Every error is one :class:`~vodrnn.errors.InputError` line
naming the file and the table.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any, TypeVar

from vodrnn.errors import InputError

T = TypeVar("T")


def unknown_key_message(key: str, known: typing.Iterable[str]) -> str:
    """``unknown key 'epoch' (did you mean 'epochs'?)``, or the list of known keys."""
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(known)}"
    return f"unknown key {key!r} ({hint})"


def check_keys(data: Any, known: typing.Collection[str], label: str) -> dict[str, Any]:
    """``data`` if it is a table whose keys are all ``known``; else an :class:`InputError` after ``label``."""
    if not isinstance(data, dict):
        raise InputError(f"{label} must be a table of key = value lines, got {data!r}")
    for key in data:
        if key not in known:
            raise InputError(f"{label} {unknown_key_message(key, known)}")
    return data


def _type_name(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin in (tuple, list):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}s"
        if origin is list:
            return f"a list of {_type_name(args[0])}s"
        if all(a is int for a in args):
            return f"a list of {len(args)} whole numbers"
        return f"a list of {len(args)} numbers" if all(a in (int, float) for a in args) else "a list"
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(hint))
    return {bool: "true or false", int: "a whole number", float: "a number", str: "a string",
            type(None): "absent"}.get(hint, getattr(hint, "__name__", str(hint)))


def convert(value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` (lists become tuples where a tuple is declared).

    Raises TypeError when it does not fit: no silent conversion of a string to a
    number or of a string to a list of letters.
    """
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        for arg in typing.get_args(hint):
            if arg is type(None) and value is None:
                return None
            try:
                return convert(value, arg)
            except TypeError:
                continue
        raise TypeError(_type_name(hint))
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise TypeError(_type_name(hint))
        args = typing.get_args(hint)
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            args = (args[0],) * len(value)
        elif len(value) != len(args):
            raise TypeError(_type_name(hint))
        try:
            items = [convert(v, a) for v, a in zip(value, args)]
        except TypeError:
            raise TypeError(_type_name(hint)) from None
        return items if origin is list else tuple(items)
    if hint is bool:
        if not isinstance(value, bool):
            raise TypeError(_type_name(hint))
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(_type_name(hint))
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise TypeError("a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise TypeError(_type_name(hint))
        return value
    if hint is Any:
        return value
    raise TypeError(f"unsupported field type {hint!r}")


def toml_value(value: Any) -> str:
    """``value`` as it is written in TOML (``true``, ``"text"``, ``[1, 2]``), for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def from_table(cls: type[T], data: Any, where: str, section: str = "",
               skip: typing.Collection[str] = ()) -> T:
    """Build the dataclass ``cls`` from the table ``data``; one :class:`InputError` on any problem.

    Parameters
    ----------
    cls : a dataclass whose fields have plain annotations (int, float, str, bool,
        tuples, lists, ``X | None``).
    data : the table (a dict from TOML or JSON).
    where : the file, for messages.
    section : the table's name in the file (``"training"`` for ``[training]``), for messages.
    skip : fields not to take from the table (the caller fills them).
    """
    label = f"{where}: [{section}]" if section else f"{where}:"
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in check_keys(data, [f.name for f in dataclasses.fields(cls) if f.name not in skip],
                                 label).items():
        try:
            values[key] = convert(value, hints[key])
        except TypeError as exc:
            raise InputError(f"{label} {key} must be {exc}, got {toml_value(value)}") from None
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:  # __post_init__ checks; InputError is a ValueError
        raise InputError(f"{label} {exc}") from None


def to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as a JSON/TOML-compatible dict (tuples as lists)."""
    def plain(v: Any) -> Any:
        return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v
    return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
