"""Loading a plug-in group (plants, controllers): every entry point's object, by name.

One broken plug-in must not take the others with it: an entry point that fails to
import, is not the expected kind of object, or fails the registry's own check is
left out and remembered with its error. Selecting it by name is one clear line
(ConfigError, exit 2 on the command line); using any other name works, after a
one-line warning on stderr naming it and its error (once per process);
`drift-testbed list --plants` / `--controllers` shows it as broken.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import re
import sys
from collections.abc import Callable

from controller.errors import ConfigError
from controller.validation import short_repr

#: the distribution whose entry points are the built-ins (pyproject.toml)
BUILT_IN_DISTRIBUTION = "drift-testbed"
# a plug-in's error text is one line of at most this many characters
_MAX_ERROR_CHARS = 300
# (group, entry point name) already warned about in this process
_warned: set[tuple[str, str]] = set()


def _canonical(dist_name: str | None) -> str | None:
    return None if dist_name is None else re.sub(r"[-_.]+", "-", dist_name).lower()


def _one_line(exc: BaseException) -> str:
    # a ConfigError is a sentence already; anything else is named by its type
    text = str(exc) if isinstance(exc, ConfigError) else f"{type(exc).__name__}: {exc}"
    text = " ".join(text.split())
    return text if len(text) <= _MAX_ERROR_CHARS else text[:_MAX_ERROR_CHARS - 3] + "..."


@dataclasses.dataclass(frozen=True)
class BrokenEntryPoint:
    """A plug-in that could not be loaded: its entry point (`value`, e.g.
    "my_pkg.plant:SPEC"), the distribution that registered it and the error, one line."""

    name: str
    value: str
    distribution: str | None
    error: str

    def describe(self, what: str) -> str:
        source = f"{self.value}" + (f", from {self.distribution}" if self.distribution else "")
        return f"{what} plug-in {self.name!r} ({source}) failed to load: {self.error}"


@dataclasses.dataclass(frozen=True)
class Group:
    """The loaded plug-ins of one entry-point group.

    | field | meaning |
    | --- | --- |
    | group, what | the entry-point group and what its objects are ("plant") |
    | loaded | {name: object} of every entry point that loaded and passed the checks |
    | distributions | {name: canonical distribution name} of each loaded one (None if unknown) |
    | broken | {name: BrokenEntryPoint} of every one that did not |
    """

    group: str
    what: str
    loaded: dict
    distributions: dict
    broken: dict

    def built_in(self, name: str) -> bool:
        """Whether `name` is registered by drift-testbed itself (not by a plug-in)."""
        return self.distributions.get(name) == BUILT_IN_DISTRIBUTION

    def warn_broken(self) -> None:
        """One stderr line per broken plug-in, the first time in this process."""
        for name, broken in sorted(self.broken.items()):
            if (self.group, name) in _warned:
                continue
            _warned.add((self.group, name))
            print(f"drift-testbed: warning: {broken.describe(self.what)}; it is left out",
                  file=sys.stderr)

    def names(self) -> list[str]:
        """The names of the objects that loaded, sorted (a broken plug-in warns once)."""
        self.warn_broken()
        return sorted(self.loaded)

    def objects(self) -> list:
        """The loaded objects, in names() order."""
        return [self.loaded[n] for n in self.names()]

    def get(self, name):
        """The object registered as `name`; ConfigError (one line) if it is unknown or
        broken. Selecting a working one warns about the broken ones."""
        if isinstance(name, str) and name in self.broken:
            raise ConfigError(self.broken[name].describe(self.what))
        if not isinstance(name, str) or name not in self.loaded:
            raise ConfigError(f"unknown {self.what} {short_repr(name)} "
                              f"(registered: {', '.join(sorted(self.loaded))})")
        self.warn_broken()
        return self.loaded[name]


def load_group(group: str, expected: type, what: str,
               check: Callable | None = None) -> Group:
    """Every entry point of `group`. Each object must be an `expected` whose `name`
    equals its entry point's, and pass `check(obj)` (which raises ConfigError to
    refuse it); one that does not is kept in Group.broken, never raised. ConfigError
    only if nothing loaded at all (drift-testbed itself is not installed)."""
    loaded: dict = {}
    distributions: dict = {}
    broken: dict = {}
    for ep in importlib.metadata.entry_points(group=group):
        if ep.name in loaded or ep.name in broken:
            continue  # the same distribution seen twice on sys.path
        dist = _canonical(ep.dist.name) if ep.dist is not None else None
        try:
            obj = ep.load()
            if not isinstance(obj, expected) or obj.name != ep.name:
                raise ConfigError(f"expected a {expected.__name__} named {ep.name!r}, got "
                                  f"{type(obj).__name__}"
                                  + (f" named {obj.name!r}" if hasattr(obj, "name") else ""))
            if check is not None:
                check(obj)
        # Any error of a plug-in's import (a missing optional dependency, a syntax error,
        # a failed assertion at import): it is the plug-in's, not this process's.
        except Exception as exc:
            broken[ep.name] = BrokenEntryPoint(ep.name, ep.value, dist, _one_line(exc))
            continue
        loaded[ep.name] = obj
        distributions[ep.name] = dist
    if not loaded:
        also = "".join(f"; {b.describe(what)}" for b in broken.values())
        raise ConfigError(f"no {what}s registered in the entry-point group {group!r} "
                          f"(is drift-testbed installed? pip install -e .){also}")
    return Group(group, what, loaded, distributions, broken)
