"""A sweep's folder: runs/<id>/ (each complete or absent), results.csv."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

from drift_testbed.outputs import write_json
from drift_testbed.tasks.api import verdict_of
from drift_testbed.tasks.drift import ROW_FIELDS, metrics_row

# metrics.json fields copied into results.csv, in this order
METRIC_COLUMNS = list(ROW_FIELDS)
TIMING_COLUMNS = {"real_time_factor", "wall_time_s"}
DETERMINISTIC_COLUMNS = ["run_id", "seed", "success", "failure_reason", "failed_criteria",
                         "error"] + [c for c in METRIC_COLUMNS if c not in TIMING_COLUMNS]


def store_run(runs_dir: Path, plan, res: dict) -> None:
    """Write one finished run atomically: files into a hidden folder, then rename, so
    runs/<id>/ exists only complete (a crash mid-write leaves nothing to skip)."""

    final = runs_dir / plan.run_id
    tmp = runs_dir / f".{plan.run_id}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for name, blob in res["files"].items():
        (tmp / name).write_bytes(blob)
    m = res["metrics"] or {}
    verdict = verdict_of(m) or {}
    record = {"run_id": plan.run_id, "index": plan.index, "seed": plan.seed,
              "params": plan.params, "overrides": list(plan.overrides),
              "success": bool(res["success"]), "failure_reason": res["failure_reason"],
              "task": verdict.get("task"), "failed_criteria": verdict.get("failed", ["error"]),
              "criteria": {c["name"]: c["passed"] for c in verdict.get("criteria", [])},
              "error": res["error"], "metrics": metrics_row(m)}
    write_json(tmp / "run.json", record)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)


def read_run(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())


def collect_rows(out: Path, plans: list) -> list[dict]:
    rows = []
    for p in plans:
        f = out / "runs" / p.run_id / "run.json"
        if not f.is_file():
            continue
        rec = json.loads(f.read_text())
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
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: "" if r.get(c) is None else r.get(c) for c in cols})
    tmp.replace(path)


def read_results_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
