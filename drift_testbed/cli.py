"""The `drift-testbed` command line.

Each subcommand lives in drift_testbed/commands/<name>.py and exposes
register(subparsers). Bad input (ConfigError, StateError, argparse errors) ends
with one line on stderr and exit code 2, never a traceback; a failed run ends
with its documented non-zero code (README "Exit codes").
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading

from controller.errors import ConfigError, StateError
from drift_testbed.commands.args import OneLineParser
from drift_testbed.outputs import OutputError, describe_os_error, is_user_os_error
from drift_testbed.sim import interrupt

# a file the command had to write could not be (README "Exit codes": 1, with one line
# naming the file and what was kept)
EXIT_OUTPUT_ERROR = 1

COMMAND_MODULES = [
    "list",
    "run",
    "equilibrium",
    "bench",
    "replay",
    "model_info",
    "plant_check",
    "phase_plane",
    "sweep",
    "matrix",
    "drive",
    "population",
    "score",
]


def build_parser(argv: list[str] | None = None) -> OneLineParser:
    """The parser of `argv`'s command (every command's when argv names none)."""
    parser = OneLineParser(
        prog="drift-testbed",
        description="NMPC-assisted drifting testbed (single-track NMPC on a MuJoCo RWD car).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=OneLineParser)
    for name in commands_to_load(argv):
        importlib.import_module(f"drift_testbed.commands.{name}").register(sub)
    return parser


def commands_to_load(argv: list[str] | None) -> list[str]:
    """The command modules to import: only the one argv starts with, else all (for the
    top-level --help, `-h run` too, and for argparse to list the choices when the name is
    wrong). Each module imports what its command needs, and all of them together cost
    ~1.0 CPU s of imports (MuJoCo, CommonRoad, Rerun, matplotlib and its neighbours)
    where `run` alone costs 0.75, `sweep` 0.4 and `list` 0.3: every command started pays
    it before it does anything."""
    args = sys.argv[1:] if argv is None else argv
    name = args[0].replace("-", "_") if args else None
    return [name] if name in COMMAND_MODULES else list(COMMAND_MODULES)


def console_main() -> int:
    """The `drift-testbed` command (and `python -m drift_testbed.cli`): main() in a
    process of its own, so it may take over SIGPIPE."""
    if hasattr(signal, "SIGPIPE") and threading.current_thread() is threading.main_thread():
        # `drift-testbed list | head`: end quietly when the reader goes away, as Unix
        # tools do, instead of a BrokenPipeError traceback. Only here: main() called
        # in-process (tests, scripts) must not make a later broken pipe kill its caller.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    if threading.current_thread() is threading.main_thread():
        # SIGTERM (timeout, a batch scheduler, kill) is handled like Ctrl-C: what was
        # written is kept, exit 143. Only here, for the same reason as SIGPIPE.
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, interrupt.raise_interrupt)
    return main()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    interrupt.reset()
    try:
        return int(args.func(args) or 0)
    except (ConfigError, StateError) as exc:
        print(f"drift-testbed {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        detail = f": {exc}" if str(exc) else ""
        print(f"drift-testbed {args.command}: interrupted{detail}", file=sys.stderr)
        return interrupt.exit_code()
    except OutputError as exc:
        # the user's disk (full, read-only, permissions), not a defect: which file, why,
        # and what was kept
        print(f"drift-testbed {args.command}: {exc}", file=sys.stderr)
        return EXIT_OUTPUT_ERROR
    except OSError as exc:
        if not is_user_os_error(exc) or os.environ.get("DRIFT_TESTBED_TRACEBACK"):
            return _internal_error(args, exc)
        where = f"{os.fsdecode(exc.filename)}: " if exc.filename else ""
        print(f"drift-testbed {args.command}: {where}{describe_os_error(exc)} (a problem of "
              "the file system, not of drift-testbed)", file=sys.stderr)
        return EXIT_OUTPUT_ERROR
    except Exception as exc:
        return _internal_error(args, exc)


def _internal_error(args, exc: Exception) -> int:
    """Not bad input (that is a ConfigError), not the user's disk: a defect. One line for
    the user, the traceback for whoever debugs it."""
    if os.environ.get("DRIFT_TESTBED_TRACEBACK"):
        raise exc
    text = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
    print(f"drift-testbed {args.command}: internal error: {text} (set "
          "DRIFT_TESTBED_TRACEBACK=1 for the traceback, and please report it)",
          file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(console_main())
