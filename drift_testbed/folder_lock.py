"""One writer per output folder: an advisory lock on FOLDER/.drift-testbed.lock.

Every command that writes a folder (run, drive, sweep, population, matrix, score) takes
it before its work and holds it to the end; a second writer is refused at once, in one
line naming the holder. flock(2) locks belong to the open file, so the kernel releases
them when the process ends in any way (SIGKILL, power loss: the lock file stays, the
lock does not). The lock file is never removed: removing it would let a third process
lock a new file while the second still holds the old one.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.outputs import OutputError, describe_os_error

try:
    import fcntl
except ImportError:  # not on POSIX: no lock (said once, when a lock is asked for)
    fcntl = None

LOCK_NAME = ".drift-testbed.lock"


class FolderLocked(ConfigError):
    """Another process writes this folder."""


class FolderLock:
    """Holds the lock of `folder` from acquire() to release() (or the process's end)."""

    def __init__(self, folder: Path, command: str, option: str = "--out"):
        self.folder, self.command, self.option = Path(folder), command, option
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._acquired = False

    def acquire(self) -> FolderLock:
        if self._acquired:
            return self
        self._acquired = True
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            self._acquired = False
            raise OutputError(self.path, describe_os_error(exc), "nothing") from exc
        if fcntl is None:
            os.close(fd)
            _warn(f"{self.folder}: no file locks on this system: nothing stops a second "
                  "writer into this folder")
            return self
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            self._acquired = False
            raise FolderLocked(f"{self.option} {self.folder}: another drift-testbed process "
                               f"is writing this folder ({holder}); wait for it to end or "
                               "choose another folder") from None
        except OSError as exc:  # e.g. ENOLCK on a network file system without locks
            os.close(fd)
            _warn(f"{self.folder}: cannot lock it ({describe_os_error(exc)}): nothing stops a "
                  "second writer into this folder")
            return self
        self._fd = fd
        info = json.dumps({"pid": os.getpid(), "command": self.command,
                           "host": socket.gethostname()}) + "\n"
        with contextlib.suppress(OSError):  # who holds it is a courtesy to the next writer
            os.ftruncate(fd, 0)
            os.pwrite(fd, info.encode(), 0)
        return self

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
        self._acquired = False

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> FolderLock:
        return self.acquire()  # a no-op on a lock lock_output_folder took

    def __exit__(self, *exc) -> None:
        self.release()


def lock_output_folder(folder: Path, command: str, option: str = "--out") -> FolderLock:
    """The lock of `folder` (created if need be), taken; use as a context manager. Raises
    FolderLocked (a ConfigError: one line, exit 2) if another process holds it."""
    return FolderLock(folder, command, option).acquire()


def _read_holder(fd: int) -> str:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
        return f"pid {int(data['pid'])}: {str(data['command'])[:40]} on {str(data['host'])[:60]}"
    except (OSError, ValueError, KeyError, TypeError):
        return "its pid is not known"


def _warn(text: str) -> None:
    print(f"drift-testbed: warning: {text}", file=sys.stderr)
