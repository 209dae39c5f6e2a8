"""Files that are whole or absent: written to a temporary name in the same folder, flushed
to the disk (fsync) and renamed into place, so a reader never sees half a file, and a
power loss leaves the old file or the new one, never an empty one. JSON without NaN.

A file that cannot be written (full disk, read-only folder, no permission) is the user's
situation, not a defect: OutputError says which file and why (drift_testbed.cli prints
it in one line, with what was kept).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import math
import os
import secrets
import zipfile
from pathlib import Path

import numpy as np

# errno values of a disk or folder the user can do something about; an OSError with one
# of these while writing or reading the user's files is reported as theirs (cli)
USER_ERRNOS = frozenset(getattr(errno, name) for name in (
    "ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "EIO", "EFBIG", "ENAMETOOLONG",
    "ENOTDIR", "EISDIR", "ELOOP", "EMFILE", "ENFILE", "EBUSY", "ETXTBSY", "ENOLCK",
    "ESTALE") if hasattr(errno, name))


class OutputError(Exception):
    """`path` could not be written (`reason`, e.g. "no space left on device"); `kept` says
    what of the command's output is on the disk nevertheless."""

    def __init__(self, path, reason: str, kept: str = ""):
        super().__init__(path, reason, kept)
        self.path, self.reason, self.kept = Path(path), reason, kept

    def __str__(self) -> str:
        return f"cannot write {self.path}: {self.reason}" + (
            f"; kept: {self.kept}" if self.kept else "")

    def with_kept(self, kept: str) -> OutputError:
        return OutputError(self.path, self.reason, kept)


def describe_os_error(exc: OSError) -> str:
    """'no space left on device' (strerror, lower case), or the exception's text."""
    text = exc.strerror or str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def is_user_os_error(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in USER_ERRNOS


# states.npz's deflate level: 1 rather than zlib's default 6 (np.savez_compressed's). On
# paper-drift's states.npz (MuJoCo) it is 37 % faster (60 against 95 ms) and the file no
# larger (1.773 against 1.782 MB): the float arrays gain little at any level (qpos 7 %,
# the plans 18 %), the few that compress well (plan times, the time column) as much at 1
NPZ_DEFLATE_LEVEL = 1


def write_npz(fh, arrays: dict) -> None:
    """np.savez_compressed(fh, **arrays) at NPZ_DEFLATE_LEVEL: the same members, each
    numpy's .npy bytes (np.load reads it as any .npz); no pickled objects."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=NPZ_DEFLATE_LEVEL) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:  # as numpy does
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def fsync_dir(folder: Path) -> None:
    """Make renames and removals in `folder` durable (a no-op where folders cannot be
    opened, e.g. on Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on folders: nothing more to do
        pass
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: Path, durable: bool = True):
    """A temporary path next to `path` to write; on success it is flushed and renamed to
    `path`, on any error removed (the old `path`, if any, is left as it was). OSError
    becomes OutputError naming `path`. durable=False: renamed without the flushes (fsync),
    for a folder that is thrown away (run_folder.RunFolderWriter)."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    try:
        # created as open() would (mode 0666 less the umask; mkstemp's 0600 would stay
        # on the renamed file)
        os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    except OSError as exc:
        raise OutputError(path, describe_os_error(exc)) from exc
    try:
        yield tmp
        if durable:
            fsync_file(tmp)
        os.replace(tmp, path)
        if durable:
            fsync_dir(path.parent)
    except OSError as exc:
        _remove(tmp)
        raise OutputError(path, describe_os_error(exc)) from exc
    except BaseException:
        _remove(tmp)
        raise


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


def write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def _clean(obj):
    """JSON without NaN/Infinity (they become null)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str):  # numpy scalar
        return _clean(obj.item())
    return obj


def json_text(data) -> str:
    return json.dumps(_clean(data), indent=2, allow_nan=False) + "\n"


def write_json(path: Path, data: dict) -> None:
    write_text(path, json_text(data))


def write_csv_rows(path: Path, rows: list[dict], cols: list[str]) -> None:
    """rows as CSV with columns cols (None as an empty cell), atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: "" if r.get(c) is None else r.get(c) for c in cols})
