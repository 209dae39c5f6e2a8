"""The command line called in the test's own process, as a subprocess would see it: its
exit code, stdout and stderr. For cases that check what a bad input or a quick command
prints and returns: a fresh interpreter per case costs ~1.3 s of imports and tells them
nothing more (an uncaught exception fails the test here as a traceback would there).
Cases that need a process of their own (signals, resource limits, a hang, an environment)
keep using subprocess."""

from __future__ import annotations

import contextlib
import dataclasses
import io

from drift_testbed import cli


@dataclasses.dataclass(frozen=True)
class Completed:
    returncode: int
    stdout: str
    stderr: str


def run_cli(*args: str) -> Completed:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(args))
        except SystemExit as exc:  # argparse's exit, as the process would have ended
            code = exc.code if isinstance(exc.code, int) else 1
    return Completed(code, out.getvalue(), err.getvalue())
