"""Checked command-line arguments: finite numbers in range, output paths that are what
they claim, argparse errors on one line."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.sim import interrupt


def add_command(sub, name: str, help: str, description: str):
    """A subcommand whose --help prints `description` laid out as written (the module
    docstring's body, docstring_body(__doc__), holds its examples)."""
    return sub.add_parser(name, help=help, description=description,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def docstring_body(doc: str) -> str:
    """A module docstring without its first paragraph (the one-line summary)."""
    return doc.split("\n\n", 1)[1]


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block): `PROG: error: MESSAGE`."""

    def error(self, message: str):  # noqa: D401 - argparse's signature
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def number(low: float = -math.inf, high: float = math.inf, unit: str = "",
           low_open: bool = False):
    """argparse type: a finite float in [low, high] ((low, high] if low_open)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        lo_ok = value > low if low_open else value >= low
        if not math.isfinite(value) or not lo_ok or value > high:
            lo = "(" if low_open else "["
            raise argparse.ArgumentTypeError(
                f"must be a finite number in {lo}{low:g}, {high:g}]{' ' + unit if unit else ''}"
                f", got {text!r}")
        return value

    return parse


def integer(low: int, high: int):
    """argparse type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {value}")
        return value

    return parse


def _check_writable(path: Path, option: str) -> None:
    """Refuse, before any work, a path whose nearest existing folder cannot be written
    (/proc, a read-only mount, no permission): otherwise the run would end with an
    OSError after it had been computed. Probed by creating and removing an empty folder
    there, as permission bits do not tell (root, special file systems)."""
    ancestor = path if path.is_dir() else path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{option} {path}: {ancestor} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".drift-testbed-probe-", dir=ancestor))
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write in {ancestor} "
                          f"({exc.strerror or exc})") from None


def path(text: str) -> Path:
    """argparse type: a non-empty path (Path("") would silently mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path")
    return Path(text)


def output_folder(path: Path, option: str = "--out") -> Path:
    """A folder to write into: it may exist (as a folder) or not yet; writable."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a folder")
    if not path.exists() and path.parent.exists() and not path.parent.is_dir():
        raise ConfigError(f"{option} {path}: {path.parent} is not a folder")
    _check_writable(path, option)
    return path


def output_file(path: Path, suffixes: tuple[str, ...], option: str = "--out") -> Path:
    """A file to write: one of `suffixes`, not a folder, in a folder that is one."""
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, expected a file name ending in "
                          f"{' or '.join(suffixes)}")
    if path.suffix.lower() not in suffixes:
        raise ConfigError(f"{option} {path}: unsupported file type {path.suffix or '(none)'!r}"
                          f" (use {' or '.join(suffixes)})")
    if path.parent.exists() and not path.parent.is_dir():
        raise ConfigError(f"{option} {path}: {path.parent} is not a folder")
    _check_writable(path, option)
    return path


def warn(command: str, text: str) -> None:
    print(f"drift-testbed {command}: warning: {text}", file=sys.stderr)


def report_lost_runs(command: str, lost: list[str]) -> bool:
    """One stderr line per run of a sweep engine that was lost (a worker died or the
    run could not be collected); True if there was any: the command then exits 1."""
    for line in lost:
        print(f"drift-testbed {command}: run lost (not kept, rerun to retry): {line}",
              file=sys.stderr)
    return bool(lost)


def report_interrupted(out: Path, finished: int, planned: int, what: str) -> int:
    """The line of a resumable study stopped by Ctrl-C or SIGTERM (what it kept, how to go
    on), and the exit code that says it was interrupted."""
    print(f"interrupted: {finished}/{planned} {what} finished and kept in {out}; run the "
          "same command again to continue", file=sys.stderr)
    return interrupt.exit_code()


MAX_WORKERS = 256  # local processes; more than cores only queue


def add_workers_arguments(parser, default: int | None = None, scheduler: bool = True) -> None:
    """--workers N | --scheduler ADDRESS, as every command that runs many runs takes them
    (check_workers refuses both at once); default None is all cores."""
    parser.add_argument("--workers", type=integer(1, MAX_WORKERS), default=default, metavar="N",
                        help="local worker processes (default: all cores)" if default is None
                        else f"local worker processes (default {default})")
    if scheduler:
        parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                            help="run on this Dask distributed scheduler instead of local "
                                 "workers")


def check_workers(args) -> None:
    if args.workers is not None and args.scheduler:
        raise ConfigError("--workers and --scheduler exclude each other (the cluster has "
                          "its own workers)")


def name_list(text: str | None, default: list[str], option: str) -> list[str]:
    """A comma-separated list of names (--plants A,B): default if not given; an empty item
    or a name given twice is one line naming the option."""
    items = list(default) if text is None else [s.strip() for s in text.split(",")]
    if not items or "" in items:
        raise ConfigError(f"{option}: empty list or empty item in {text!r}")
    twice = sorted({i for i in items if items.count(i) > 1})
    if twice:
        raise ConfigError(f"{option}: {', '.join(twice)} given more than once")
    return items


SET_HELP = "override a scenario field for every run (repeatable)"
PLANT_HELP = "run on another registered plant (as `run --plant`)"


def add_scenario_arguments(parser, command: str, set_help: str = SET_HELP,
                           plant_help: str = PLANT_HELP) -> None:
    """--out DIR (default runs/<command>-<scenario>, see scenario_output_folder), --set and
    --plant, as the commands that run a scenario take them."""
    parser.add_argument("--out", type=path, default=None,
                        help=f"output folder (default: runs/{command}-<scenario>)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help=set_help)
    parser.add_argument("--plant", default=None, metavar="NAME", help=plant_help)


def scenario_output_folder(args, command: str, name: str) -> Path:
    """--out, or runs/<command>-<name> (add_scenario_arguments' default), checked."""
    return output_folder(args.out or Path("runs") / f"{command}-{name}")


def add_quiet_argument(parser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
