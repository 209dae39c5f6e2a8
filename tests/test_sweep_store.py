"""The sweep store survives what a power loss or a full disk leaves: a stored run whose
files do not parse or are not whole is rerun and reported, never reused and never
fatal, and results.csv and summary.json are rebuilt from the store."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from drift_testbed import cli
from drift_testbed.run_folder import MARKER
from drift_testbed.sweep.plan import RunPlan
from drift_testbed.sweep.store import (
    DETERMINISTIC_COLUMNS,
    collect_rows,
    scan_store,
    store_run,
)

SHORT = Path(__file__).parent / "data" / "short-drift.toml"


def _plan(i: int) -> RunPlan:
    return RunPlan(i, f"{i:04d}-abcdef0123", 0, {"friction": 1.0}, ("plant.friction_scale=1.0",))


def _result(run_id: str) -> dict:
    metrics = {"termination": "completed", "spun_out": False, "events": [],
               "nmpc": {"qp_failures": 0}, "activated_at_s": 3.0}
    return {"run_id": run_id, "metrics": metrics, "success": True, "failure_reason": "",
            "error": "", "files": {"metrics.json": json.dumps(metrics).encode(),
                                   "timeseries.csv": b"time_s,speed_mps\n0,1\n0.01,1\n",
                                   "states.npz": b"PK-not-read-by-the-store"}}


STORED = ["metrics.json", "timeseries.csv", "states.npz", "run.json", MARKER]


@pytest.mark.parametrize("damage", ["emptied", "zeroed", "cut", "removed", "garbled"])
def test_every_damaged_stored_file_makes_its_run_a_rerun(tmp_path, damage):
    runs = tmp_path / "runs"
    runs.mkdir()
    plans = [_plan(i) for i in range(len(STORED) + 1)]
    for p in plans:
        store_run(runs, p, _result(p.run_id))
    assert set(scan_store(runs, plans).reusable) == {p.run_id for p in plans}
    for p, name in zip(plans, STORED, strict=False):  # the last plan stays whole
        path = runs / p.run_id / name
        blob = path.read_bytes()
        if damage == "emptied":
            path.write_bytes(b"")
        elif damage == "zeroed":
            path.write_bytes(bytes(len(blob)))
        elif damage == "cut":
            path.write_bytes(blob[: len(blob) // 2])
        elif damage == "removed":
            path.unlink()
        else:
            path.write_bytes(blob[:-2] + b"#!")
    scan = scan_store(runs, plans)
    assert list(scan.reusable) == [plans[-1].run_id]
    assert [rid for rid, _ in scan.damaged] == [p.run_id for p in plans[:-1]]
    assert scan.damaged_text().startswith(f"{len(STORED)} runs rerun: damaged (")
    assert [r["run_id"] for r in collect_rows(tmp_path, plans, scan)] == [plans[-1].run_id]


def test_a_half_written_run_is_not_in_the_store(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    plans = [_plan(0)]
    (runs / f".{plans[0].run_id}.partial").mkdir()  # a writer killed before its rename
    (runs / f".{plans[0].run_id}.partial" / "run.json").write_text("{}")
    scan = scan_store(runs, plans)
    assert scan.reusable == {} and scan.damaged == []
    assert not (runs / f".{plans[0].run_id}.partial").exists()  # cleared for the rerun


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _deterministic(rows: list[dict]) -> list[dict]:
    return [{k: r[k] for k in r if k in DETERMINISTIC_COLUMNS or k in ("index", "friction")}
            for r in rows]


@pytest.mark.slow
def test_a_resume_reruns_each_damaged_run_and_rebuilds_the_results(tmp_path, capsys):
    out = tmp_path / "sweep"
    # 3.5 s on the nominal plant: activation at 3 s, so the rows have numbers to compare;
    # each run's figures too, so that every kind of stored file is damaged below
    args = ["sweep", str(SHORT), "--plant", "single-track", "--set", "duration_s=3.5",
            "--vary", "friction=0.8:1.0:2", "--plots", "--workers", "1", "--quiet",
            "--out", str(out)]
    assert cli.main(args) == 0
    capsys.readouterr()
    first = _read(out / "results.csv")
    summary = json.loads((out / "summary.json").read_text())
    ids = [r["run_id"] for r in first]
    names = sorted(p.name for p in (out / "runs" / ids[0]).iterdir())
    assert {"run.json", MARKER, "metrics.json", "timeseries.csv", "states.npz", "plant.json",
            "time_history.png"} <= set(names)
    # each stored file of a finished run emptied (power loss) in one run and zeroed in
    # place (same size) in the other; results.csv and summary.json removed
    for i, name in enumerate(names):
        for rid, damage in zip(ids, ("emptied", "zeroed") if i % 2 else ("zeroed", "emptied"),
                               strict=True):
            path = out / "runs" / rid / name
            path.write_bytes(b"" if damage == "emptied" else bytes(path.stat().st_size))
    (out / "results.csv").unlink()
    (out / "summary.json").unlink()
    assert cli.main(args) == 0
    captured = capsys.readouterr()
    assert "2 runs rerun: damaged" in captured.err
    assert "2/2 runs (0 reused, 2 rerun: damaged)" in captured.out
    again = _read(out / "results.csv")
    assert _deterministic(again) == _deterministic(first)
    # the summary has no timing in it: rebuilt from the store, it is the same
    assert json.loads((out / "summary.json").read_text()) == summary
    # and the whole store again: nothing left to rerun
    assert cli.main(args) == 0
    assert "2/2 runs (2 reused)" in capsys.readouterr().out
    shutil.rmtree(out / "runs" / ids[0])  # a run gone is simply computed again
    assert cli.main(args) == 0
    assert "2/2 runs (1 reused)" in capsys.readouterr().out
