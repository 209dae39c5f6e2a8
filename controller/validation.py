"""Field validation shared by the settings dataclasses."""

from __future__ import annotations

import dataclasses
import math
import types
import typing

from controller.errors import ConfigError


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
                raise ConfigError(f"{name}.{f.name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"{name}.{f.name}: must be finite, got {value!r}")
            object.__setattr__(obj, f.name, float(value))
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{name}.{f.name}: expected an integer, got {value!r}")
        elif kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{name}.{f.name}: expected true/false, got {value!r}")
        elif kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{name}.{f.name}: expected a string, got {value!r}")
        elif isinstance(kind, types.UnionType | typing._UnionGenericAlias):  # Optional[...]
            continue


def require(cond: bool, obj, field: str, message: str) -> None:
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
