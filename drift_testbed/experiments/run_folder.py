"""Reading a finished run's folder back (replay, phase-plane --from): a broken or
foreign folder is one clear error, never a traceback."""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from drift_testbed.config import read_text_file

# a run folder's timeseries.csv is at most 360 000 rows (1 h at 100 Hz) of ~30 numbers
MAX_TIMESERIES_BYTES = 200_000_000
# no state of a run comes near this (positions in m over an hour at 100 m/s: 4e5)
MAX_ABS_VALUE = 1e9


def check_run_folder(run_dir: Path, command: str) -> Path:
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise ConfigError(f"{command}: {run_dir}: no such folder")
    if not run_dir.is_dir():
        raise ConfigError(f"{command}: {run_dir}: not a folder (give the folder written by "
                          "`drift-testbed run`)")
    return run_dir


def read_timeseries(run_dir: Path, command: str, required: tuple[str, ...] = ("time_s",),
                    finite: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """timeseries.csv as {column: float array}; empty cells are NaN. `required` columns
    must exist; `finite` ones, where the file has them, hold finite numbers within
    MAX_ABS_VALUE in every row."""
    path = check_run_folder(run_dir, command) / "timeseries.csv"
    if not path.is_file():
        raise ConfigError(f"{command}: {path} not found (is {run_dir} a finished run folder?)")
    if (Path(run_dir) / "metrics.json").is_file():
        kind = read_metrics(run_dir, command).get("kind")
        if kind == "convergence":
            raise ConfigError(f"{command}: {run_dir} is a convergence run folder (one block "
                              "per initial state); give a drift run's folder")
    if path.stat().st_size > MAX_TIMESERIES_BYTES:
        raise ConfigError(f"{command}: {path}: larger than a run's timeseries can be")
    try:
        raw = path.read_bytes().decode("utf-8")
        rows = list(csv.reader(io.StringIO(raw)))
    except (UnicodeDecodeError, csv.Error, OSError) as exc:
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
    if not isinstance(data, dict):
        raise ConfigError(f"{command}: {path}: expected a JSON object")
    return data


def read_metrics(run_dir: Path, command: str) -> dict:
    """metrics.json as a dict ({} if the folder has none)."""
    path = Path(run_dir) / "metrics.json"
    if not path.exists():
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
    if not path.exists():
        return {}
    try:
        # our own handle: np.load leaves its file open when the archive is broken
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            return {k: np.array(npz[k]) for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise ConfigError(f"{command}: {path}: not a readable states file ({exc})") from None
