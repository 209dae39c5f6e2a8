"""Writing a run's files: metrics.json, timeseries.csv, plots."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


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


def write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")
    tmp.replace(path)


def write_convergence_outputs(out: Path, scenario, runs, metrics: dict) -> list[Path]:
    from drift_testbed.plots import convergence_figure

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "metrics.json", metrics)
    written = [out / "metrics.json"]
    csv_path = out / "timeseries.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run"] + (runs[0].recorder.columns if runs else []))
        for r in runs:
            r.recorder.write_rows(w, lead=[r.name])
    written.append(csv_path)
    if runs:
        convergence_figure(runs, metrics["equilibrium"], out / "convergence.png",
                           scenario.vehicle.steering_ratio)
        written.append(out / "convergence.png")
    return written
