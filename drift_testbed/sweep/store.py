"""A sweep's store: DIR/runs/<id>/, each a complete run folder or absent; results.csv.

Crash safety: each run's folder is written and flushed (fsync) in a hidden sibling and
renamed into place (drift_testbed.run_folder.write_run_folder), with complete.json
listing every file's size and SHA-256 and run.json the sweep's record of the run. A
resume (scan_store) reuses a stored run only if every file is whole and parses; a run
that is not (a power loss, a disk that filled up, a file someone emptied) is rerun and
said so, never reused and never fatal. results.csv and summary.json are rebuilt from
the store each time. Sweeps and populations share it.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.outputs import json_text, write_csv_rows
from drift_testbed.run_folder import (
    MARKER,
    open_run_folder,
    read_json_object,
    read_metrics,
    write_run_folder,
)
from drift_testbed.tasks.api import verdict_of
from drift_testbed.tasks.drift import ROW_FIELDS, metrics_row

# metrics.json fields copied into results.csv, in this order
METRIC_COLUMNS = list(ROW_FIELDS)
TIMING_COLUMNS = {"real_time_factor", "wall_time_s"}
DETERMINISTIC_COLUMNS = ["run_id", "seed", "success", "failure_reason", "failed_criteria",
                         "error"] + [c for c in METRIC_COLUMNS if c not in TIMING_COLUMNS]
RUN_RECORD = "run.json"


def store_run(runs_dir: Path, plan, res: dict) -> None:
    """Write one finished run as a complete run folder, atomically (write_run_folder):
    runs/<id>/ exists only complete (a crash mid-write leaves nothing to skip)."""
    m = res["metrics"] or {}
    verdict = verdict_of(m) or {}
    record = {"run_id": plan.run_id, "index": plan.index, "seed": plan.seed,
              "params": plan.params, "overrides": list(plan.overrides),
              "success": bool(res["success"]), "failure_reason": res["failure_reason"],
              "task": verdict.get("task"), "failed_criteria": verdict.get("failed", ["error"]),
              "criteria": {c["name"]: c["passed"] for c in verdict.get("criteria", [])},
              "error": res["error"], "metrics": metrics_row(m)}
    if plan.scenario_patch is not None:
        record["scenario_patch"] = plan.scenario_patch
    files = dict(res["files"])
    files[RUN_RECORD] = json_text(record).encode()
    write_run_folder(runs_dir / plan.run_id, files, kind="drift",
                     termination=m.get("termination"))


@dataclasses.dataclass(frozen=True)
class StoredRun:
    record: dict  # run.json
    metrics: dict | None  # metrics.json, if the run has one (an errored run has none)


def read_stored_run(folder: Path, command: str = "sweep") -> StoredRun:
    """A stored run, every file checked against its complete.json and run.json /
    metrics.json parsed; ConfigError (one line) if anything is missing, cut or foreign."""
    rf = open_run_folder(folder, command, kinds=("drift",))
    if not rf.has(RUN_RECORD):
        raise ConfigError(f"{command}: {folder}: damaged: no {RUN_RECORD} listed in {MARKER}")
    rf.verify(command)
    rec = read_json_object(folder / RUN_RECORD, command, "run record")
    ok = (rec.get("run_id") == Path(folder).name and isinstance(rec.get("success"), bool)
          and isinstance(rec.get("failure_reason"), str | None)
          and isinstance(rec.get("error"), str) and isinstance(rec.get("metrics"), dict))
    if not ok:
        raise ConfigError(f"{command}: {folder / RUN_RECORD}: damaged: not the record this "
                          "run's sweep wrote")
    metrics = read_metrics(folder, command) if rf.has("metrics.json") else None
    if metrics is not None and metrics.get("termination") == "interrupted":
        raise ConfigError(f"{command}: {folder}: an interrupted run (not a result)")
    if metrics is None and not rec["error"]:
        raise ConfigError(f"{command}: {folder}: damaged: a run without metrics.json or error")
    return StoredRun(rec, metrics)


@dataclasses.dataclass
class StoreScan:
    reusable: dict[str, StoredRun]  # run id -> its stored run, whole
    damaged: list[tuple[str, str]]  # (run id, why) of stored runs that must be rerun

    def damaged_text(self) -> str:
        """'2 runs rerun: damaged (0003-ab12: ...; 0007-cd34: ...)', or ''."""
        if not self.damaged:
            return ""
        n = len(self.damaged)
        shown = "; ".join(f"{rid}: {why}" for rid, why in self.damaged[:2])
        more = f"; {n - 2} more" if n > 2 else ""
        return f"{n} run{'s' if n != 1 else ''} rerun: damaged ({shown}{more})"


def scan_store(runs_dir: Path, plans, command: str = "sweep") -> StoreScan:
    """Which planned runs the store holds whole (reused by a resume) and which it holds
    damaged (rerun); hidden .partial folders a killed writer left are removed (the
    caller holds the folder's lock)."""
    runs_dir = Path(runs_dir)
    if runs_dir.is_dir():
        for entry in os.scandir(runs_dir):
            if entry.name.startswith(".") and entry.name.endswith(".partial"):
                shutil.rmtree(entry.path, ignore_errors=True)
    reusable, damaged = {}, []
    for p in plans:
        folder = runs_dir / p.run_id
        if not os.path.lexists(folder):
            continue
        try:
            reusable[p.run_id] = read_stored_run(folder, command)
        except ConfigError as exc:
            why = (str(exc).removeprefix(f"{command}: ").replace(f"{folder}/", "")
                   .replace(f"{folder}: ", "").replace(str(folder), p.run_id))
            damaged.append((p.run_id, why[:160]))
    return StoreScan(reusable, damaged)


def collect_rows(out: Path, plans, scan: StoreScan | None = None) -> list[dict]:
    """results.csv rows of the planned runs the store holds whole, in plan order."""
    scan = scan or scan_store(out / "runs", plans)
    rows = []
    for p in plans:
        stored = scan.reusable.get(p.run_id)
        if stored is None:
            continue
        rec = stored.record
        row = {"run_id": p.run_id, "index": p.index, "seed": p.seed, **p.params,
               "success": rec["success"], "failure_reason": rec["failure_reason"],
               "failed_criteria": ";".join(rec.get("failed_criteria", [])),
               "criteria": rec.get("criteria", {})}
        row.update(rec["metrics"])
        row["error"] = rec["error"]
        rows.append(row)
    return rows


def results_columns(param_names: list[str], extra: list[str] | None = None) -> list[str]:
    return (["run_id", "index", "seed", *param_names, "success", "failure_reason",
             "failed_criteria", *(extra or [])] + METRIC_COLUMNS + ["error"])


def write_results_csv(path: Path, rows: list[dict], param_names: list[str],
                      extra: list[str] | None = None) -> None:
    write_csv(path, rows, results_columns(param_names, extra))


def write_csv(path: Path, rows: list[dict], cols: list[str]) -> None:
    """rows as CSV with columns cols (None as an empty cell), replacing path atomically
    so that an interrupted write never leaves half a table."""
    write_csv_rows(path, rows, cols)
