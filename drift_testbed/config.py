"""Building typed settings from scenario dictionaries, with errors that name the field.

Every error raised here is a ConfigError whose message starts with the place
it comes from (file and dotted field), so the command line can print one line.
Text files are read as UTF-8 with a size limit, TOML with a nesting limit, so a
binary, huge or pathologically nested input is refused in one line as well.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import stat
import tomllib
import types
import typing
from pathlib import Path

from controller.errors import ConfigError
from controller.validation import short_repr

# A scenario is a few kB; 1 MB leaves room for long recorded driver tables (a drive of
# 10 min at 100 Hz is about 0.5 MB of TOML) and refuses files that are not scenarios.
MAX_TEXT_FILE_BYTES = 1_000_000
# Scenarios nest tables two levels deep ([vehicle.motor]) and lists two ([[V, ...], ...]).
MAX_NESTING = 8


def _a(what: str) -> str:
    return f"{'an' if what[:1].lower() in 'aeiou' else 'a'} {what}"


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _refuse(path: Path, mode: int, what: str):
    kind = _kind_of(mode)
    raise ConfigError(f"{path}: is {kind}, expected {_a(what)}" if kind.startswith("a ")
                      else f"{path}: {kind}, expected {_a(what)}")


def open_regular_file(path: Path, what: str = "file"):
    """`path` opened for reading in binary mode, or a ConfigError naming the file if it is
    missing, unreadable, or not a regular file (a folder, FIFO, device, socket): those are
    refused before a byte is read, as reading a FIFO waits for a writer and a device such
    as /dev/zero never ends. O_NONBLOCK: opening a FIFO does not wait for a writer."""
    path = Path(path)
    try:
        # stat first: opening a device can do something (a tape rewinds); fstat below
        # again, for a file swapped in between
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            _refuse(path, mode, what)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, expected {_a(what)}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            _refuse(path, mode, what)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular_file(path: Path, what: str = "file",
                      max_bytes: int = MAX_TEXT_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most max_bytes (see open_regular_file)."""
    path = Path(path)
    with open_regular_file(path, what) as fh:
        try:
            size = os.fstat(fh.fileno()).st_size
            if size > max_bytes:
                raise ConfigError(f"{path}: {size} bytes, larger than the {max_bytes} "
                                  f"bytes {_a(what)} may have")
            raw = fh.read(max_bytes + 1)  # bounded, should the file grow while read
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise ConfigError(f"{path}: larger than the {max_bytes} bytes {_a(what)} may have")
    return raw


def read_text_file(path: Path, what: str = "file") -> str:
    """The file's text, or a ConfigError naming the file (missing, not a regular file,
    unreadable, too large, not UTF-8)."""
    path = Path(path)
    raw = read_regular_file(path, what)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): is it {_a(what)}?"
                          ) from None


def _depth(value, limit: int) -> int:
    """Nesting depth of tables and lists, without recursion (stops past `limit`)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list | tuple):
            depth += 1
            deepest = max(deepest, depth)
            if depth > limit:
                return depth
            children = node.values() if isinstance(node, dict) else node
            stack.extend((child, depth) for child in children)
    return deepest


def parse_toml(text: str, source: str) -> dict:
    """TOML text as a dict; syntax errors and absurd nesting are one ConfigError line."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested deeper than TOML parsing allows") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    if _depth(data, MAX_NESTING) > MAX_NESTING:
        raise ConfigError(f"{source}: tables or lists nested deeper than {MAX_NESTING} levels "
                          "(a scenario needs 2)")
    return data


def _type_name(kind) -> str:
    return getattr(kind, "__name__", str(kind))


def _coerce(value, kind, where: str):
    """Check one scalar / list value against a dataclass field type."""
    origin = typing.get_origin(kind)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {short_repr(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond any float
            raise ConfigError(f"{where}: must be finite, got an integer of "
                              f"{len(str(abs(value)))} digits") from None
        if not math.isfinite(number):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return number
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {short_repr(value)}")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {short_repr(value)}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {short_repr(value)}")
        return value
    if origin in (tuple, list):
        args = typing.get_args(kind)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {short_repr(value)}")
        inner = args[0] if args else float
        return tuple(_coerce(v, inner, f"{where}[{i}]") for i, v in enumerate(value))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where)
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {short_repr(value)}")
        return build(kind, value, where)
    raise ConfigError(f"{where}: unsupported type {_type_name(kind)}")


def build(cls, data: dict, where: str, sep: str = "."):
    """cls(**data) with unknown keys, missing required keys, wrong types and the class's
    own validation errors reported as `where.key: ...` (`where<sep>key`)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table, got {short_repr(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(
                f"{where}{sep}{key}: unknown key (known: {', '.join(sorted(fields))})"
            )
        kwargs[key] = _coerce(value, hints[key], f"{where}{sep}{key}")
    for name, f in fields.items():
        required = (f.default is dataclasses.MISSING
                    and f.default_factory is dataclasses.MISSING)
        if required and name not in kwargs:
            raise ConfigError(f"{where}{sep}{name}: missing")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        # "ClassName.field: message" from the class's validation -> "where.field: message"
        text = str(exc)
        prefix = f"{cls.__name__}."
        if text.startswith(prefix):
            raise ConfigError(f"{where}{sep}{text[len(prefix):]}") from None
        raise ConfigError(f"{where}: {text}") from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


def parse_override(text: str, option: str = "--set",
                   form: str = "section.key=value") -> tuple[list[str], object]:
    """'section.key=value' -> (['section', 'key'], value); value parsed as TOML, else string.
    option / form: how the error messages name the argument the text came from."""
    if "=" not in text:
        raise ConfigError(f"{option} {short_repr(text)}: expected {form}")
    path, raw = text.split("=", 1)
    keys = path.strip().split(".")
    if not all(_KEY.match(k) for k in keys):
        raise ConfigError(f"{option} {short_repr(text)}: {short_repr(path.strip())} is not a "
                          "dotted key like nmpc.horizon_steps")
    if len(keys) > MAX_NESTING:
        raise ConfigError(f"{option} {short_repr(text)}: key nested deeper than {MAX_NESTING}")
    try:
        value = parse_toml(f"v = {raw.strip()}", "--set")["v"]
    except ConfigError:
        value = raw.strip()
    return keys, value


def apply_patch(data: dict, patch: dict) -> dict:
    """Return a copy of a nested dict with the values of `patch` (a nested dict of the
    same shape) set over it, section by section: settings passed as data, not as --set
    text to be parsed back."""
    out = copy.deepcopy(data)
    for key, value in patch.items():
        if isinstance(value, dict):
            child = out.get(key, {})
            if not isinstance(child, dict):
                raise ConfigError(f"{key!r} is not a section")
            out[key] = apply_patch(child, value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Return a copy of a nested dict with --set overrides applied."""
    out = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = out
        for k in keys[:-1]:
            child = node.setdefault(k, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {short_repr(text)}: {k!r} is not a section")
            node = child
        node[keys[-1]] = value
    return out
