"""The run-folder protocol: a run folder is complete or visibly incomplete.

Writing (every writer: `run`, `drive`, convergence runs, sweep and population runs,
matrix cells):
- each file is written under a hidden staging folder in the run folder, flushed to the
  disk (fsync), then renamed into place; the staging folder is removed at the end;
- complete.json (MARKER) is written last: {"complete": true, "kind", "termination",
  "files": {name: {"bytes", "sha256"}}}. It vouches for exactly the files it lists;
- a writer that cannot finish (full disk, read-only folder, a second interrupt while
  writing) keeps the files it had finished and leaves complete.json with
  "complete": false, the reason and what is missing, or no complete.json at all (killed);
- an existing complete.json is removed before the first file of a new run replaces one
  of the old run's, so a folder never pairs one run's record with another's files.
  Until then the folder keeps its previous complete run;
- one writer per folder: drift_testbed.folder_lock.

Reading (replay, phase-plane --from, sweep resume, population and score readers):
open_run_folder refuses, in one line naming what is missing, a folder without a
complete.json saying complete, a file it lists that is gone, cut or changed; a run that
ended as `interrupted` is complete as files but not a finished run, and readers say so
(interrupted_note). read_run_folder is the whole check for readers that take a folder's
metrics as a result.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from drift_testbed.config import open_regular_file, read_regular_file, read_text_file
from drift_testbed.outputs import (
    OutputError,
    atomic_path,
    describe_os_error,
    fsync_dir,
    fsync_file,
    json_text,
)
from drift_testbed.sim.interrupt import deferred_interrupts, interrupt_text

MARKER = "complete.json"
FORMAT = 1
STAGE_PREFIX = ".drift-testbed-writing-"
# the files of a run folder by kind: what a folder without a record is said to miss
EXPECTED_FILES = {
    "drift": ("timeseries.csv", "metrics.json", "states.npz", "plant.json"),
    "convergence": ("timeseries.csv", "metrics.json"),
}
# a run folder's timeseries.csv is at most 360 000 rows (1 h at 100 Hz) of ~30 numbers
MAX_TIMESERIES_BYTES = 200_000_000
# states.npz of an hour-long run with plans and wheel data stays well below this
MAX_STATES_BYTES = 2_000_000_000
# no state of a run comes near this (positions in m over an hour at 100 m/s: 4e5)
MAX_ABS_VALUE = 1e9
# complete.json lists a few files; anything much larger is not one
MAX_MARKER_BYTES = 100_000


def digest(path: Path) -> dict:
    """{"bytes", "sha256"} of a file, as complete.json lists it."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"bytes": size, "sha256": h.hexdigest()}


def _digest_bytes(blob: bytes) -> dict:
    return {"bytes": len(blob), "sha256": hashlib.sha256(blob).hexdigest()}


def _record(kind: str, termination: str | None, files: dict, complete: bool = True,
            **extra) -> dict:
    return {"complete": complete, "format": FORMAT, "kind": kind,
            "termination": termination, **extra, "files": files}


def _old_record_complete(out: Path) -> bool:
    try:
        return json.loads((out / MARKER).read_text()).get("complete") is True
    except (OSError, ValueError, AttributeError):
        return False


def _remove_marker(out: Path, durable: bool = True) -> None:
    try:
        (out / MARKER).unlink()
    except FileNotFoundError:
        return
    if durable:
        fsync_dir(out)


# --- writing a folder in place (run, drive, convergence) -------------------------------------

class RunFolderWriter:
    """Writes the files of one run into `out` by the protocol above.

        with RunFolderWriter(out, "drift") as w:
            with w.file("timeseries.csv") as path:
                recorder.write_csv(path)
            with w.folder() as stage:        # a function that writes several files
                figures(stage)
            w.finish(termination="completed")

    The first Ctrl-C / SIGTERM while the block runs is held until the folder is
    finished (sim.interrupt.deferred_interrupts). An error (OSError: OutputError naming
    the file and what was kept) keeps the files finished so far, marked incomplete.

    durable=False skips the flushes to the disk (fsync) and nothing else: for a folder
    that is read back and thrown away (a sweep worker's, whose files the parent stores
    with write_run_folder, flushed); the order of the renames and complete.json is kept.
    """

    def __init__(self, out: Path, kind: str, durable: bool = True):
        self.out, self.kind, self.durable = Path(out), kind, durable
        self.stage: Path | None = None
        self.staged: list[str] = []  # finished files, in the order written
        self.current: str | None = None  # the file being written (for error messages)
        self.current_what: str | None = None  # or what was, where the file is not known
        self.finished = False
        self._defer = None

    def __enter__(self) -> RunFolderWriter:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            remove_stale_stages(self.out)
            self.stage = Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-",
                                               dir=self.out))
        except OSError as exc:
            raise OutputError(Path(exc.filename or self.out), describe_os_error(exc),
                              self._kept_text([])) from exc
        self._defer = deferred_interrupts(str(self.out))
        self._defer.__enter__()
        return self

    @contextlib.contextmanager
    def file(self, name: str):
        """A path to write `name` to; the file counts as finished when the block ends."""
        _check_name(name)
        self.current = name
        path = self.stage / name
        yield path
        if self.durable:
            fsync_file(path)
        self.staged.append(name)
        self.current = None

    @contextlib.contextmanager
    def folder(self, what: str = "files", first: str | None = None):
        """The staging folder, for a function that writes several files (`what`) into a
        folder; the files it made count as finished when the block ends. `first`: the
        file it writes first, named in an error before any file exists."""
        before = set(os.listdir(self.stage))
        self.current = None
        try:
            yield self.stage
        except BaseException as exc:
            # which file failed: the error's own file name if it has one; else `first` if
            # nothing was made yet (some writers remove their half-written file); else
            # only what was being written
            filename = getattr(exc, "filename", None)
            made = [n for n in os.listdir(self.stage)
                    if n not in before and not n.startswith(".")]
            if filename and Path(os.fsdecode(filename)).parent == self.stage:
                self.current = Path(os.fsdecode(filename)).name
            elif not made and first is not None:
                self.current = first
            else:
                self.current_what = what
            raise
        for name in sorted(set(os.listdir(self.stage)) - before):
            if not name.startswith(".") and (self.stage / name).is_file():
                if self.durable:
                    fsync_file(self.stage / name)
                self.staged.append(name)

    def write_bytes(self, name: str, blob: bytes) -> None:
        with self.file(name) as path:
            path.write_bytes(blob)

    def finish(self, termination: str | None, **extra) -> None:
        """Move every finished file into place and write complete.json last."""
        files = {name: digest(self.stage / name) for name in self.staged}
        self._commit()
        self.current = MARKER
        with atomic_path(self.out / MARKER, durable=self.durable) as tmp:
            tmp.write_text(json_text(_record(self.kind, termination, files, **extra)))
        self.current = None
        self.finished = True

    def _commit(self) -> None:
        _remove_marker(self.out, self.durable)
        for name in self.staged:
            self.current = name
            os.replace(self.stage / name, self.out / name)
        if self.durable:
            fsync_dir(self.out)

    def _kept_text(self, kept: list[str], previous_complete: bool = False) -> str:
        if kept:
            return (f"{', '.join(kept)} in {self.out} (an incomplete run folder: readers "
                    "refuse it)")
        if previous_complete:
            return f"nothing of this run ({self.out} still holds its previous complete run)"
        return f"nothing of this run ({self.out} has no complete run)"

    def __exit__(self, exc_type, exc, tb) -> None:
        defer, self._defer = self._defer, None
        try:
            if self.finished:
                self._cleanup()
            else:
                self._keep_what_is_finished(exc)  # raises OutputError for disk errors
                if exc is None:
                    raise RuntimeError("a run folder writer ended without finish()")
        except BaseException as error:
            if defer is not None:  # the handlers back, a held signal dropped: errors first
                defer.__exit__(type(error), error, error.__traceback__)
            raise
        if defer is not None:
            if exc is None:
                defer.__exit__(None, None, None)  # raises KeyboardInterrupt if one was held
            else:
                defer.__exit__(exc_type, exc, tb)

    def _keep_what_is_finished(self, exc: BaseException | None) -> None:
        """After an error: move the finished files into place, with a complete.json that
        says complete: false, why and what is missing (best effort: on a full disk the
        record itself may not fit; no record is incomplete too)."""
        previous = _old_record_complete(self.out)
        failed_name, stage = self.current, self.stage
        kept: list[str] = []
        with contextlib.suppress(OSError):  # the unfinished file first: room for the rest
            for entry in os.scandir(stage):
                if entry.name not in self.staged and entry.is_file(follow_symlinks=False):
                    os.unlink(entry.path)
        with contextlib.suppress(OSError):
            if self.staged:
                already = [n for n in self.staged if (self.out / n).exists()
                           and not (stage / n).exists()]
                digests = {n: digest(stage / n) for n in self.staged if n not in already}
                digests.update({n: digest(self.out / n) for n in already})
                _remove_marker(self.out)
                kept = list(already)
                for name in self.staged:
                    if name not in already:
                        os.replace(stage / name, self.out / name)
                        kept.append(name)
                fsync_dir(self.out)
                missing = [n for n in EXPECTED_FILES.get(self.kind, ()) if n not in kept]
                record = _record(self.kind, None, {n: digests[n] for n in kept},
                                 complete=False, reason=_reason(exc, failed_name),
                                 missing=missing)
                with atomic_path(self.out / MARKER) as tmp:
                    tmp.write_text(json_text(record))
        self._cleanup()
        kept_text = self._kept_text(kept, previous and not kept)
        if isinstance(exc, OutputError):
            raise exc.with_kept(kept_text) from exc
        if isinstance(exc, OSError):
            path = (self.out / failed_name if failed_name
                    else _outside_stage(exc.filename, stage, self.out))
            reason = describe_os_error(exc) + (
                f" (writing {self.current_what})" if self.current_what and not failed_name
                else "")
            raise OutputError(path, reason, kept_text) from exc

    def _cleanup(self) -> None:
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None


def _reason(exc: BaseException, name: str | None) -> str:
    where = f" {name}" if name else ""
    if isinstance(exc, KeyboardInterrupt):
        return f"{interrupt_text()} while writing{where}"
    if isinstance(exc, OutputError):
        return f"could not write {exc.path.name}: {exc.reason}"
    if isinstance(exc, OSError):
        return f"could not write{where}: {describe_os_error(exc)}"
    return f"writing{where} stopped by an error: {type(exc).__name__}"


def _outside_stage(filename, stage: Path | None, out: Path) -> Path:
    """The user's path for a file the writer was staging (the stage is an internal name)."""
    if not filename:
        return out
    path = Path(os.fsdecode(filename))
    if stage is not None and path.parent == stage:
        return out / path.name
    return path


def _plain_name(name: str) -> bool:
    return bool(name) and "/" not in name and "\\" not in name and name not in (".", "..")


def _check_name(name: str) -> None:
    if not name or "/" in name or "\\" in name or name.startswith(".") or name == MARKER:
        raise ValueError(f"not a run folder file name: {name!r}")


def remove_stale_stages(out: Path) -> None:
    """Staging folders a killed writer left: those of a process that is gone (the name
    holds the writer's pid; a writer that holds the folder's lock is the only live one)."""
    for entry in os.scandir(out):
        if entry.name.startswith(STAGE_PREFIX) and entry.is_dir(follow_symlinks=False):
            pid = entry.name[len(STAGE_PREFIX):].split("-", 1)[0]
            if not (pid.isdigit() and _alive(int(pid))) or int(pid) == os.getpid():
                shutil.rmtree(entry.path, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # it exists, owned by another user
        return True
    return True


# --- writing a whole folder at once (sweep and population runs, matrix cells) ----------------

def write_run_folder(final: Path, files: dict[str, bytes], *, kind: str,
                     termination: str | None, **extra) -> None:
    """Replace the folder `final` by one holding `files` and complete.json: written and
    flushed in a hidden sibling folder, then renamed, so `final` is the old folder, the
    new one, or absent (a resume recomputes it), never half of one."""
    final = Path(final)
    tmp = final.parent / f".{final.name}.partial"
    name = None
    try:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        listed = {}
        for name, blob in files.items():
            _check_name(name)
            with open(tmp / name, "wb") as fh:
                fh.write(blob)
                fh.flush()
                os.fsync(fh.fileno())
            listed[name] = _digest_bytes(blob)
        name = MARKER
        with open(tmp / MARKER, "w") as fh:
            fh.write(json_text(_record(kind, termination, listed, **extra)))
            fh.flush()
            os.fsync(fh.fileno())
        fsync_dir(tmp)
        name = None
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        fsync_dir(final.parent)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputError(final / name if name else final, describe_os_error(exc)) from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def record_folder(folder: Path, kind: str, termination: str | None = "completed") -> None:
    """Write complete.json for the files `folder` holds now: for folders made by hand
    (tests, files converted from another layout) that a reader should take as complete."""
    folder = Path(folder)
    files = {p.name: digest(p) for p in sorted(folder.iterdir())
             if p.is_file() and not p.name.startswith(".") and p.name != MARKER}
    with atomic_path(folder / MARKER) as tmp:
        tmp.write_text(json_text(_record(kind, termination, files)))


# --- reading -------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RunFolder:
    """A run folder whose complete.json says complete (open_run_folder)."""

    path: Path
    record: dict

    @property
    def kind(self) -> str:
        return self.record["kind"]

    @property
    def termination(self) -> str | None:
        return self.record.get("termination")

    @property
    def files(self) -> dict:
        return self.record["files"]

    @property
    def interrupted(self) -> bool:
        return self.termination == "interrupted"

    def has(self, name: str) -> bool:
        return name in self.files

    def verify(self, command: str) -> None:
        """Every listed file as complete.json describes it (size, then SHA-256); ConfigError
        naming the first that is not."""
        for name, want in self.files.items():
            path = self.path / name
            if not _regular(path):
                raise ConfigError(f"{command}: {self.path}: damaged run folder: {name} is "
                                  f"missing (listed in {MARKER})")
            size = path.stat().st_size
            if size != want["bytes"]:
                raise ConfigError(f"{command}: {path}: damaged: {size} bytes, the run wrote "
                                  f"{want['bytes']} (cut or changed after the run)")
            try:
                got = digest(path)["sha256"]
            except OSError as exc:
                raise ConfigError(f"{command}: {path}: cannot read: "
                                  f"{describe_os_error(exc)}") from None
            if got != want["sha256"]:
                raise ConfigError(f"{command}: {path}: damaged: its content is not what the "
                                  f"run wrote ({MARKER} has another SHA-256)")


def check_run_folder(run_dir: Path, command: str) -> Path:
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise ConfigError(f"{command}: {run_dir}: no such folder")
    if not run_dir.is_dir():
        raise ConfigError(f"{command}: {run_dir}: not a folder (give the folder written by "
                          "`drift-testbed run`)")
    return run_dir


def _present(run_dir: Path, names) -> list[str]:
    return [n for n in names if (run_dir / n).is_file()]


def open_run_folder(run_dir: Path, command: str,
                    kinds: tuple[str, ...] | None = None) -> RunFolder:
    """The folder's completion record, checked: ConfigError (one line) if the folder is
    incomplete (no complete.json, or one that says it is not complete), of another kind
    than `kinds`, or if a file it lists is gone. Contents are checked by the readers
    and, against the record, by RunFolder.verify()."""
    run_dir = check_run_folder(run_dir, command)
    marker = run_dir / MARKER
    if not os.path.lexists(marker):
        expected = EXPECTED_FILES["drift"]
        missing = [MARKER] + [n for n in expected if n not in _present(run_dir, expected)]
        raise ConfigError(f"{command}: {run_dir}: incomplete run folder: no {MARKER} (the run "
                          "was killed, its writing failed, or it is still running); missing: "
                          f"{', '.join(missing)}")
    record = _read_record(marker, command)
    if record["complete"] is not True:
        missing = [str(m) for m in record.get("missing") or []
                   if isinstance(m, str)] or ["(not listed)"]
        reason = str(record.get("reason") or "the writing did not finish")[:200]
        raise ConfigError(f"{command}: {run_dir}: incomplete run folder: {reason}; missing: "
                          f"{', '.join(missing)}")
    if kinds is not None and record["kind"] not in kinds:
        if record["kind"] == "convergence":
            raise ConfigError(f"{command}: {run_dir} is a convergence run folder (one block "
                              "per initial state); give a drift run's folder")
        raise ConfigError(f"{command}: {run_dir}: a {record['kind']!r} run folder; give a "
                          f"{' or '.join(kinds)} run's folder")
    gone = [n for n in record["files"] if not os.path.lexists(run_dir / n)]
    if gone:
        raise ConfigError(f"{command}: {run_dir}: damaged run folder: missing {', '.join(gone)}"
                          f" (listed in {MARKER})")
    odd = [n for n in record["files"] if not _regular(run_dir / n)]
    if odd:
        raise ConfigError(f"{command}: {run_dir}: damaged run folder: {', '.join(odd)} not a "
                          "regular file (a run writes files)")
    return RunFolder(run_dir, record)


def _regular(path: Path) -> bool:
    """A regular file (or a link to one): a run writes no FIFOs or devices, and reading
    one would wait or never end."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def _read_record(marker: Path, command: str) -> dict:
    try:
        text = read_regular_file(marker, "completion record", MAX_MARKER_BYTES).decode("utf-8")
        data = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ConfigError(f"{command}: {marker}: damaged completion record (not JSON): the "
                          "folder cannot be taken as complete") from None
    except ConfigError as exc:
        raise ConfigError(f"{command}: {exc}") from None
    if isinstance(data, dict) and data.get("complete") is False:
        return data  # incomplete whatever else it says: the reader says why and stops
    files = data.get("files") if isinstance(data, dict) else None
    ok = (isinstance(data, dict) and isinstance(data.get("complete"), bool)
          and isinstance(data.get("kind"), str) and isinstance(files, dict)
          and all(isinstance(n, str) and _plain_name(n) and isinstance(f, dict)
                  and isinstance(f.get("bytes"), int) and isinstance(f.get("sha256"), str)
                  for n, f in files.items()))
    if not ok:
        raise ConfigError(f"{command}: {marker}: damaged completion record (not the fields "
                          "drift-testbed writes): the folder cannot be taken as complete")
    return data


def interrupted_note(folder: RunFolder, command: str, metrics: dict | None = None) -> str | None:
    """The one line a reader prints for a run that was interrupted (None otherwise)."""
    if not folder.interrupted:
        return None
    until = (metrics or {}).get("sim_duration_s")
    known = isinstance(until, int | float) and math.isfinite(until)
    part = f" after {until:.2f} s" if known else ""
    return (f"drift-testbed {command}: note: {folder.path} is an incomplete run: interrupted"
            f"{part}, not a finished run; reading the part it kept")


def read_run_folder(run_dir: Path, command: str,
                    kinds: tuple[str, ...] | None = ("drift",)) -> tuple[RunFolder, dict]:
    """(folder, metrics) of a complete run folder, every listed file verified against the
    record: the one check for readers that take a folder's metrics as a result (sweep and
    population resume, scorecards). ConfigError if anything is missing or damaged; an
    interrupted run is returned (folder.interrupted): the caller decides."""
    folder = open_run_folder(run_dir, command, kinds)
    if not folder.has("metrics.json"):
        raise ConfigError(f"{command}: {folder.path}: damaged run folder: no metrics.json "
                          f"listed in {MARKER}")
    metrics = read_metrics(folder.path, command)
    folder.verify(command)
    return folder, metrics


def read_timeseries(run_dir: Path, command: str, required: tuple[str, ...] = ("time_s",),
                    finite: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """timeseries.csv as {column: float array}; empty cells are NaN. `required` columns
    must exist; `finite` ones, where the file has them, hold finite numbers within
    MAX_ABS_VALUE in every row."""
    path = check_run_folder(run_dir, command) / "timeseries.csv"
    if not os.path.lexists(path):
        raise ConfigError(f"{command}: {path} not found (is {run_dir} a finished run folder?)")
    try:
        raw = read_regular_file(path, "timeseries file", MAX_TIMESERIES_BYTES).decode("utf-8")
        rows = list(csv.reader(io.StringIO(raw)))
    except ConfigError as exc:
        raise ConfigError(f"{command}: {exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(f"{command}: {path}: not a readable CSV file ({exc})") from None
    if len(rows) < 2:
        raise ConfigError(f"{command}: {path}: no samples")
    header = rows[0]
    missing = [c for c in required if c not in header]
    if missing:
        raise ConfigError(f"{command}: {path}: no {', '.join(missing)} column (not a drift run "
                          "folder?)")
    if len(set(header)) != len(header):
        raise ConfigError(f"{command}: {path}: repeated column names")
    values = np.full((len(rows) - 1, len(header)), np.nan)
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ConfigError(f"{command}: {path}: line {i} has {len(row)} fields, the header "
                              f"{len(header)}")
        for j, cell in enumerate(row):
            if cell == "":
                continue
            try:
                values[i - 2, j] = float(cell)
            except ValueError:
                raise ConfigError(f"{command}: {path}: line {i}, column {header[j]}: "
                                  f"{cell[:40]!r} is not a number") from None
    t = values[:, header.index("time_s")]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ConfigError(f"{command}: {path}: time_s must be finite and increasing")
    for c in (c for c in finite if c in header):
        col = values[:, header.index(c)]
        bad = np.flatnonzero(~(np.abs(col) <= MAX_ABS_VALUE))
        if bad.size:
            raise ConfigError(f"{command}: {path}: line {bad[0] + 2}, column {c}: "
                              f"{float(col[bad[0]])!r} is not a finite number within "
                              f"{MAX_ABS_VALUE:g} (a run writes none)")
    return {c: values[:, j] for j, c in enumerate(header)}


def read_json_object(path: Path, command: str, what: str) -> dict:
    """A JSON object file of a run folder (metrics.json, plant.json), ConfigError if it
    is not one."""
    try:
        data = json.loads(read_text_file(path, what))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{command}: {path}: not valid JSON ({exc.msg}, line "
                          f"{exc.lineno})") from None
    except ConfigError as exc:
        raise ConfigError(f"{command}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{command}: {path}: expected a JSON object")
    return data


def read_metrics(run_dir: Path, command: str) -> dict:
    """metrics.json as a dict ({} if the folder has none)."""
    path = Path(run_dir) / "metrics.json"
    if not os.path.lexists(path):
        return {}
    data = read_json_object(path, command, "metrics file")
    events = data.get("events", [])
    if not isinstance(events, list) or not all(
            isinstance(e, dict) and isinstance(e.get("text"), str)
            and isinstance(e.get("time_s"), int | float) and math.isfinite(e["time_s"])
            for e in events):
        raise ConfigError(f"{command}: {path}: events must be a list of "
                          "{time_s, kind, level, text}")
    return data


def read_states(run_dir: Path, command: str) -> dict[str, np.ndarray]:
    """states.npz as {name: array} ({} if absent); no pickled objects are loaded."""
    path = Path(run_dir) / "states.npz"
    if not os.path.lexists(path):
        return {}
    try:
        # our own handle: np.load leaves its file open when the archive is broken
        with open_regular_file(path, "states file") as fh:
            if os.fstat(fh.fileno()).st_size > MAX_STATES_BYTES:
                raise ConfigError(f"{path}: larger than a run's states file can be")
            with np.load(fh, allow_pickle=False) as npz:
                return {k: np.array(npz[k]) for k in npz.files}
    except ConfigError as exc:
        raise ConfigError(f"{command}: {exc}") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise ConfigError(f"{command}: {path}: not a readable states file ({exc})") from None
