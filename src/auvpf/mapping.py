"""Frozen dataclasses from plain mappings (TOML, YAML, JSON): the one parser of every config.

:func:`dataclass_from_mapping` turns a mapping into an instance of a dataclass,
checking what the dataclass's annotations say and nothing more: unknown keys,
missing required keys, the basic type of each value (bool, int, float, str, a
tuple and its items, a nested dataclass as a nested table, ``X | None``). Lists
become tuples for tuple fields, an integral float (``5.0``) becomes an int for an
int field, an int becomes a float for a float field.

Ranges are declared once, on the fields (:func:`ranged`: ``dt: float = ranged(0.1,
0.01, 0.5, unit="s")``), and checked here by :func:`check_ranges`: from a mapping
before the dataclass is built (so the error names the file and the dotted key), and
by the dataclass's ``__post_init__`` for an instance built in code. The rules that
tie fields together (``lo <= hi`` pairs, ``knot_s <= horizon_s``) stay as small
explicit checks in the dataclass after the ranges.

Every error is one :class:`ConfigError` line naming where (a file, ``command
line``, ...), the key as a dotted path from the top table (``agent.batch_size``)
and the value::

    c.toml: unknown key 'agent.batch' (known keys: algo, actor_lr, ...)
    c.toml: agent.batch_size must be an integer, got 'big'
    c.toml: task.dt = 1000000.0 is out of range: must be in [0.01, 0.5] s
    v.toml: missing table 'limits'

This module sits in the lowest layer (it imports nothing from auvpf), so that the
vehicle loader and the task, training and sweep configs all share it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = [
    "ConfigError",
    "Range",
    "check_ranges",
    "dataclass_from_mapping",
    "field_range",
    "ranged",
    "read_value",
]

T = TypeVar("T")


class ConfigError(ValueError):
    """An unknown key or an invalid value in a configuration (any auvpf config or file)."""


def read_value(text: str) -> Any:
    """The value of a command line's ``KEY=VALUE``: JSON where the text parses as JSON (a
    number, ``true``, ``null``, a list), else the text itself as a string
    (``auvpf train --set``, ``auvpf ship --guidance-change``)."""
    try:
        return json.loads(text)
    except ValueError:
        return text


@dataclasses.dataclass(frozen=True)
class Range:
    """The allowed values of a number: ``lo <= v <= hi`` (``<`` at an open end), finite.

    ``unit`` follows the range in an error (``"s"``, ``"m/s"``); ``why`` is a short
    reason added in parentheses. An int field's range admits integers only (its
    annotation says so, :func:`check_ranges`).
    """

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    why: str = ""

    def __contains__(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        def num(x: float) -> str:  # exact, and short where that is exact too (1e+08)
            short = f"{x:g}"
            if float(x).is_integer() and (abs(x) < 1e7 or float(short) != x):
                return str(int(x))
            return short

        if self.lo == -math.inf and self.hi == math.inf:
            text = "finite"
        elif self.hi == math.inf:
            text = f"{'>' if self.lo_open else '>='} {num(self.lo)}"
        elif self.lo == -math.inf:
            text = f"{'<' if self.hi_open else '<='} {num(self.hi)}"
        else:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            text = f"in {left}{num(self.lo)}, {num(self.hi)}{right}"
        unit = f" {self.unit}" if self.unit else ""
        why = f" ({self.why})" if self.why else ""
        return f"{text}{unit}{why}"


def ranged(
    default: Any = dataclasses.MISSING,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    unit: str = "",
    lo_open: bool = False,
    hi_open: bool = False,
    why: str = "",
) -> Any:
    """A dataclass field with its allowed range (:class:`Range`) in its metadata.

    ``default`` may be left out (a required field). A tuple field's range holds for
    each of its items; ``None`` passes an optional (``float | None``) field.
    """
    rng = Range(lo, hi, lo_open, hi_open, unit, why)
    return dataclasses.field(default=default, metadata={"range": rng})


def field_range(f: dataclasses.Field[Any]) -> Range | None:
    """The :class:`Range` declared on a dataclass field (:func:`ranged`), or None."""
    return f.metadata.get("range")


def _wants_int(tp: Any) -> bool:
    """Whether a ranged field of annotation ``tp`` holds integers (``int``, ``tuple[int, ...]``,
    ``int | None``)."""
    if tp is int:
        return True
    args = [a for a in typing.get_args(tp) if a is not type(None) and a is not Ellipsis]
    return bool(args) and all(_wants_int(a) for a in args)


def _check_values(cls: type, values: Mapping[str, Any], where: str, table: str) -> None:
    """Every ranged field of ``cls`` among ``values`` is a finite number (an integer for an
    int field) in its range; one ConfigError line naming where, the key, the value and the
    range otherwise."""
    hints = _hints(cls)
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        rng = field_range(f)
        if rng is None or f.name not in values:
            continue
        value = values[f.name]
        if value is None and type(None) in typing.get_args(hints.get(f.name)):
            continue
        many = isinstance(value, list | tuple)
        is_int = _wants_int(hints.get(f.name))
        start = f"{where}: " if where else ""
        start += f"{_qual(table, f.name)} = {list(value) if many else value!r}"
        kind = (
            ("integers" if is_int else "numbers")
            if many
            else ("an integer" if is_int else "a number")
        )
        for v in _flat(value) if many else [value]:
            if (
                isinstance(v, bool)
                or not isinstance(v, numbers.Real)
                or (is_int and not isinstance(v, numbers.Integral))
            ):
                raise ConfigError(f"{start} must be {kind} {rng}")
            if v not in rng:
                each = "each item " if many else ""
                raise ConfigError(f"{start} is out of range: {each}must be {rng}")


def _flat(value: Any) -> Any:
    """The numbers of a (nested) list or tuple, in order (a tuple of tuples' range holds
    for every number in it)."""
    for v in value:
        if isinstance(v, list | tuple):
            yield from _flat(v)
        else:
            yield v


def check_ranges(obj: Any, where: str, table: str = "", *, only: Any = None) -> None:
    """Check every ranged field of the dataclass instance ``obj`` (:func:`ranged`).

    Parameters
    ----------
    obj
        A dataclass instance.
    where
        The start of the error (a file's path, ``"task config"``); empty for none.
    table
        The dotted name of ``obj`` inside its file (``"paths"``), so that an error
        names ``paths.turn_max_deg``.
    only
        Field names to check (all when omitted).

    Raises
    ------
    ConfigError
        A value that is not a finite number (an integer for an int field; a boolean
        is not a number) or lies outside its range, in one line:
        ``task config: dt = 1000000.0 is out of range: must be in [0.01, 0.5] s``.
    """
    names = [f.name for f in dataclasses.fields(obj)] if only is None else list(only)
    _check_values(type(obj), {n: getattr(obj, n) for n in names}, where, table)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _qual(table: str, key: str) -> str:
    return f"{table}.{key}" if table else key


def dataclass_from_mapping(cls: type[T], data: Any, where: str, *, table: str = "") -> T:
    """An instance of the dataclass ``cls`` from the mapping ``data``.

    Parameters
    ----------
    cls
        A dataclass; its fields' annotations say what each key takes.
    data
        A mapping of field names to values, or an instance of ``cls`` (returned as is).
    where
        Where the mapping comes from (a file's path, ``"command line"``): the start
        of every error.
    table
        The dotted name of this mapping inside the file (``"agent"``), so that an
        error names ``agent.batch_size``; empty for the top level.

    Raises
    ------
    ConfigError
        An unknown key (the error lists the known ones), a missing required key, or
        a value of the wrong type or outside its declared range (the error names the
        key, the value and the range). Errors of the dataclass's own checks
        (``__post_init__``) pass through unchanged.
    """
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        what = f"{table} must be a table" if table else "expected a table"
        raise ConfigError(f"{where}: {what}, got {data!r}")
    fields = [f for f in dataclasses.fields(cls) if f.init]  # type: ignore[arg-type]
    known = [f.name for f in fields]
    hints = _hints(cls)
    for key in data:
        if key not in known:
            raise ConfigError(
                f"{where}: unknown key {_qual(table, str(key))!r} (known keys: {', '.join(known)})"
            )
    kwargs: dict[str, Any] = {}
    for f in fields:
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                what = "table" if dataclasses.is_dataclass(hints.get(f.name)) else "key"
                raise ConfigError(f"{where}: missing {what} {_qual(table, f.name)!r}")
            continue
        kwargs[f.name] = _convert(hints.get(f.name, Any), data[f.name], where, _qual(table, f.name))
    _check_values(cls, kwargs, where, table)
    return cls(**kwargs)


def options_from_json_file(cls: type[T], path: Any, what: str, *, table: str = "") -> T:
    """The dataclass ``cls`` from the JSON mapping in the file ``path`` (a controller's
    options file: ``mpc:FILE.json``, ``pid-avoid:FILE.json``), checked as
    :func:`dataclass_from_mapping` checks it; every error names the file (``what`` says
    whose options they are: ``"MPC"``).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        A file that is not JSON; :class:`ConfigError` a key or value it refuses.
    """
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} options file {path}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read {what} options ({exc})") from None
    return dataclass_from_mapping(cls, data, str(path), table=table)


def _is_int(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return False
    return isinstance(v, numbers.Integral) or (math.isfinite(v) and int(v) == v)


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _describe(tp: Any) -> str:
    """What a value of type ``tp`` must be, in words ("an integer", "a list of 3 numbers")."""
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if dataclasses.is_dataclass(tp):
        return "a table"
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        plural = {bool: "true/false values", int: "integers", float: "numbers", str: "strings"}
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {plural.get(args[0], 'values')}"
        if args and len(set(args)) == 1:
            return f"a list of {len(args)} {plural.get(args[0], 'values')}"
        return f"a list of {len(args)} values"
    if origin in (dict, Mapping):
        return "a table"
    if origin in (typing.Union, types.UnionType):
        return " or ".join("none" if a is type(None) else _describe(a) for a in args)
    return getattr(tp, "__name__", str(tp))


class _Wrong(Exception):
    """A value that does not fit its annotation (turned into one ConfigError line)."""


def _convert(tp: Any, value: Any, where: str, qual: str) -> Any:
    try:
        return _fit(tp, value, where, qual)
    except _Wrong:
        raise ConfigError(f"{where}: {qual} must be {_describe(tp)}, got {value!r}") from None


def _fit(tp: Any, value: Any, where: str, qual: str) -> Any:
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise _Wrong
        return dataclass_from_mapping(tp, value, where, table=qual)
    if tp is bool:
        if not isinstance(value, bool):
            raise _Wrong
        return value
    if tp is int:
        if not _is_int(value):
            raise _Wrong
        return int(value)
    if tp is float:
        if not _is_number(value):
            raise _Wrong
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _Wrong
        return value
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _fit(a, value, where, qual)
            except _Wrong:
                continue
        raise _Wrong
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise _Wrong
        if len(args) == 2 and args[1] is Ellipsis:
            items = [args[0]] * len(value)
        elif args:
            if len(value) != len(args):
                raise _Wrong
            items = list(args)
        else:
            return tuple(value)
        return tuple(_fit(a, v, where, f"{qual}[{i}]") for i, (a, v) in
                     enumerate(zip(items, value, strict=True)))  # fmt: skip
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise _Wrong
        return dict(value)
    return value  # an annotation this helper does not check (left to the dataclass)
