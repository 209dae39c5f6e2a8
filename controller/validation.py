"""Field validation shared by the settings dataclasses."""

from __future__ import annotations

import dataclasses
import math
import types
import typing

from controller.errors import ConfigError


def short_repr(value) -> str:
    """repr of a bad value, cut so an error message stays one readable line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_fields(obj) -> None:
    """Raise ConfigError if a dataclass field has the wrong type or is not finite.

    bool is not accepted for float fields, ints are (and converted to float).
    """
    hints = typing.get_type_hints(type(obj))
    name = type(obj).__name__
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        kind = hints[f.name]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{name}.{f.name}: expected a number, got {short_repr(value)}")
            if not math.isfinite(value):
                raise ConfigError(f"{name}.{f.name}: must be finite, got {short_repr(value)}")
            object.__setattr__(obj, f.name, float(value))
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{name}.{f.name}: expected an integer, got {short_repr(value)}")
        elif kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{name}.{f.name}: expected true/false, got {short_repr(value)}")
        elif kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{name}.{f.name}: expected a string, got {short_repr(value)}")
        elif isinstance(kind, types.UnionType | typing._UnionGenericAlias):  # Optional[...]
            continue


def require(cond: bool, obj, field: str, message: str) -> None:
    """Raise ConfigError "Class.field: message" unless cond (a settings check)."""
    if not cond:
        raise ConfigError(f"{type(obj).__name__}.{field}: {message}")


def replace_checked(obj, **changes):
    """dataclasses.replace that names the class when a key is unknown."""
    names = {f.name for f in dataclasses.fields(obj)}
    for key in changes:
        if key not in names:
            raise ConfigError(
                f"{type(obj).__name__}: unknown field {key!r} (known: {', '.join(sorted(names))})"
            )
    return dataclasses.replace(obj, **changes)


def require_range(obj, field: str, low: float, high: float, *, low_open: bool = False,
                  high_open: bool = False, unit: str = "", why: str = "") -> None:
    """Bound a numeric field: low <= value <= high (or < where open), with the reason."""
    value = getattr(obj, field)
    ok = (value > low if low_open else value >= low) and (
        value < high if high_open else value <= high)
    if not ok:
        lo, hi = "(" if low_open else "[", ")" if high_open else "]"
        text = f"must be in {lo}{low:g}, {high:g}{hi}{' ' + unit if unit else ''}"
        raise ConfigError(f"{type(obj).__name__}.{field}: {text}{f' ({why})' if why else ''}, "
                          f"got {short_repr(value)}")
