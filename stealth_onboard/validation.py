"""Reading untrusted YAML mappings field by field, with errors that name the file and field.

Used by the scenario loader and the daemon's configuration: each value is checked where it is
read, and the first problem raises a :class:`FieldError` such as
``missions/x.yaml: threats[3].c2: expected a positive number, got -1``.
Nothing is returned half-read: callers build their frozen objects only after every field passed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml


class FieldError(ValueError):
    """A bad value in a file: ``source`` (the file), ``field`` (a dotted path), ``expected``."""

    def __init__(self, source: str, field: str, expected: str, got: Any = None,
                 detail: str = ""):
        self.source, self.field, self.expected, self.got = source, field, expected, got
        message = f"{source}: {field or '(top level)'}: expected {expected}"
        if got is not None:
            message += f", got {got!r}"
        if detail:
            message += f" ({detail})"
        super().__init__(message)


_MISSING = object()


def load_yaml_mapping(path: str | Path, what: str = "file") -> dict:
    """Parse a YAML file whose top level must be a mapping; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise FieldError(str(path), "", f"a readable {what}", detail=exc.strerror or str(exc)
                         ) from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown place"
        raise FieldError(str(path), "", "valid YAML", detail=f"syntax error at {where}"
                         ) from exc
    if not isinstance(data, Mapping):
        raise FieldError(str(path), "", "a mapping of fields at the top level",
                         got=type(data).__name__)
    return dict(data)


class Fields:
    """A view of one mapping at ``prefix`` in ``source``, reading typed, checked values."""

    def __init__(self, data: Any, source: str, prefix: str = ""):
        self.source, self.prefix = source, prefix
        if not isinstance(data, Mapping):
            raise FieldError(source, prefix, "a mapping", got=_short(data))
        self.data = data
        self._read: set[str] = set()

    def path(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.prefix}[{key}]"
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, expected: str, got: Any = None, detail: str = "") -> FieldError:
        return FieldError(self.source, self.path(key), expected, got, detail)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self._read.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise self.error(key, "a value (the field is missing)")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, positive: bool = False,
               integer: bool = False) -> float:
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        kind = "an integer" if integer else "a number"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, kind, _short(value))
        if not math.isfinite(value):
            raise self.error(key, "a finite number", value)
        if integer and value != int(value):
            raise self.error(key, "an integer", value)
        if positive and value <= 0:
            raise self.error(key, "a positive number", value)
        if min is not None and value < min:
            raise self.error(key, f"a number >= {min}", value)
        if max is not None and value > max:
            raise self.error(key, f"a number <= {max}", value)
        return int(value) if integer else float(value)

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None
               ) -> str:
        value = self.raw(key, default)
        if value is default and default is not _MISSING:
            return value
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, "a non-empty string", _short(value))
        if choices is not None and value not in choices:
            raise self.error(key, f"one of {', '.join(choices)}", value)
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, "true or false", _short(value))
        return value

    def sub(self, key: str, default: Any = _MISSING) -> Fields:
        value = self.raw(key, default)
        return Fields({} if value is None else value, self.source, self.path(key))

    def items(self, key: str, default: Any = _MISSING) -> list[Fields]:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, "a list", _short(value))
        return [Fields(v, self.source, f"{self.path(key)}[{i}]") for i, v in enumerate(value)]

    def pair(self, key: str) -> tuple[float, float]:
        value = self.raw(key)
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float))
                       or not math.isfinite(v) for v in value)):
            raise self.error(key, "a list of two finite numbers [min, max]", _short(value))
        lo, hi = float(value[0]), float(value[1])
        if not lo < hi:
            raise self.error(key, "[min, max] with min < max", value)
        return lo, hi

    def reject_unknown(self) -> None:
        """Raise for any key that was never read: a typo must not pass silently."""
        unknown = sorted(str(k) for k in self.data if k not in self._read)
        if unknown:
            raise self.error(unknown[0], "a known field name (this one is not recognised)")


def _short(value: Any) -> Any:
    text = repr(value)
    return value if len(text) <= 60 else text[:57] + "..."
