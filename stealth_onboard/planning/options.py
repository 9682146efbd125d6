"""Typed, frozen planner options, checked field by field.

Each planner's options are a frozen dataclass whose fields carry a checker in their metadata
(``option(default, check)``). A checker turns a given value into the field's typed value
(a list of numbers into a tuple of floats, a mapping into a nested options object) or raises
:class:`OptionError` naming the field. Construction runs every field's checker, so a bad
value is an error naming it whether it comes from code (``ImprovedAStarOptions(horizon=0)``)
or from a configuration file: :func:`options_from` reads a mapping one field at a time, and
the daemon's configuration turns its :class:`OptionError` into one naming the file and
``planner.options.<field>``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = [
    "OptionError",
    "boolean",
    "check_field",
    "check_fields",
    "choice",
    "nested",
    "number",
    "numbers_tuple",
    "option",
    "option_names",
    "options_from",
    "or_auto",
    "or_none",
]

T = TypeVar("T")
Check = Callable[[Any], Any]


class OptionError(ValueError):
    """A bad planner option: ``field`` is its name (dotted inside nested options)."""

    def __init__(self, field: str, expected: str, got: Any = None):
        self.field, self.expected, self.got = field, expected, got
        message = f"{field}: expected {expected}"
        if got is not None:
            message += f", got {got!r}"
        super().__init__(message)


class _Bad(Exception):
    """Raised by a checker: ``expected`` says what the field takes (the field is added by
    :func:`check_field`)."""

    def __init__(self, expected: str, got: Any = None, field: str = ""):
        super().__init__(expected)
        self.expected, self.got, self.field = expected, got, field


def option(default: Any, check: Check) -> Any:
    """A dataclass field with a default and a checker (see the module docstring)."""
    return dataclasses.field(default=default, metadata={"check": check})


# ---------------------------------------------------------------------------- checkers
def number(*, min: float | None = None, max: float | None = None, above: float | None = None,
           below: float | None = None, integer: bool = False, finite: bool = True) -> Check:
    """A real number (not a bool) within the bounds; ``integer``: a whole number -> int."""
    parts = []
    if above is not None:
        parts.append(f"> {above:g}")
    if min is not None:
        parts.append(f">= {min:g}")
    if below is not None:
        parts.append(f"< {below:g}")
    if max is not None:
        parts.append(f"<= {max:g}")
    kind = "an integer" if integer else ("a finite number" if finite else "a number")
    expected = kind + (" " + " and ".join(parts) if parts else "")

    def check(v):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise _Bad(expected, v)
        x = float(v)
        if math.isnan(x) or (finite and not math.isfinite(x)):
            raise _Bad(expected, v)
        if integer and (not math.isfinite(x) or x != int(x)):
            raise _Bad(expected, v)
        if ((above is not None and not x > above) or (min is not None and not x >= min)
                or (below is not None and not x < below) or (max is not None and not x <= max)):
            raise _Bad(expected, v)
        return int(x) if integer else x
    check.expected = expected
    return check


def boolean(v):
    if not isinstance(v, bool):
        raise _Bad("true or false", v)
    return v


boolean.expected = "true or false"


def choice(*values: str) -> Check:
    expected = "one of " + ", ".join(repr(v) for v in values)

    def check(v):
        if not isinstance(v, str) or v not in values:
            raise _Bad(expected, v)
        return v
    check.expected = expected
    return check


def or_none(inner: Check) -> Check:
    expected = f"None (null) or {inner.expected}"

    def check(v):
        return None if v is None else _inner(inner, v, expected)
    check.expected = expected
    return check


def or_auto(inner: Check) -> Check:
    expected = f"'auto' or {inner.expected}"

    def check(v):
        return "auto" if isinstance(v, str) and v == "auto" else _inner(inner, v, expected)
    check.expected = expected
    return check


def _inner(inner: Check, v, expected: str):
    try:
        return inner(v)
    except _Bad as bad:
        raise _Bad(expected if not bad.field else bad.expected, v if not bad.field else bad.got,
                   bad.field) from None


def numbers_tuple(item: Check, *, nonempty: bool = True,
                  must_contain: float | None = None) -> Check:
    """A list or tuple of numbers, each checked by ``item`` -> a tuple of floats."""
    expected = f"a {'non-empty ' if nonempty else ''}list of numbers ({item.expected})"
    if must_contain is not None:
        expected += f" that includes {must_contain:g}"

    def check(v):
        if isinstance(v, str | bytes | Mapping) or not hasattr(v, "__iter__"):
            raise _Bad(expected, v)
        values = list(v)
        if nonempty and not values:
            raise _Bad(expected, v)
        try:
            out = tuple(item(x) for x in values)
        except _Bad:
            raise _Bad(expected, _plain(v)) from None
        if must_contain is not None and must_contain not in out:
            raise _Bad(expected, _plain(v))
        return out
    check.expected = expected
    return check


def nested(cls: type[T]) -> Check:
    """An options object of ``cls``, or a mapping of its fields (checked field by field)."""
    expected = f"a {cls.__name__} or a mapping of its fields ({', '.join(option_names(cls))})"

    def check(v):
        if isinstance(v, cls):
            return v
        if not isinstance(v, Mapping):
            raise _Bad(expected, v)
        try:
            return options_from(cls(), v)
        except OptionError as exc:  # the nested field's name, checked by options_from
            raise _Bad(exc.expected, exc.got, exc.field) from None
    check.expected = expected
    return check


def _plain(v):
    try:
        return list(v)
    except TypeError:
        return v


# ---------------------------------------------------------------------------- use
def option_names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def check_field(cls, name: str, value: Any) -> Any:
    """``value`` checked as ``cls``'s field ``name``: the typed value, or an
    :class:`OptionError` naming the field (an unknown name is one too)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    f = fields.get(name)
    if f is None:
        raise OptionError(name, f"an option of {cls.__name__} (one of "
                          f"{', '.join(sorted(fields))})")
    try:
        return f.metadata["check"](value)
    except _Bad as bad:
        sub = f"{name}.{bad.field}" if bad.field else name
        raise OptionError(sub, bad.expected, bad.got) from None


def check_fields(obj) -> None:
    """Run every field's checker on a frozen options object and store the typed values
    (call from ``__post_init__``)."""
    for f in dataclasses.fields(obj):
        object.__setattr__(obj, f.name, check_field(type(obj), f.name, getattr(obj, f.name)))


def options_from(base: T, values: Mapping[str, Any]) -> T:
    """``base`` with ``values`` in place of its fields, each name and value checked on its
    own first (the first bad one raises :class:`OptionError` naming it)."""
    if not isinstance(values, Mapping):
        raise OptionError("(options)", "a mapping of option names to values", values)
    checked = {}
    for name, value in values.items():
        if not isinstance(name, str):
            raise OptionError(str(name), "option names that are strings")
        checked[name] = check_field(type(base), name, value)
    return dataclasses.replace(base, **checked) if checked else base
