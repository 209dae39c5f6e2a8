"""summary.json of a sweep: success rate, failed criteria, per-criterion and
per-parameter rates, error statistics, worst runs. Success is each run's task verdict
(drift_testbed.tasks)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# --- summary and plots ------------------------------------------------------------------

def _worst_key(r: dict):
    hold = r.get("hold_sideslip_rms_error_rad")
    return (bool(r["success"]), -(hold if hold is not None else math.inf))


def summarise(rows: list[dict], param_names: list[str], planned: int, task) -> dict:
    """task: the scenario's Task (its id and thresholds are the success definition)."""
    n = len(rows)
    ok = sum(bool(r["success"]) for r in rows)
    # every failed criterion of every failed run (a run can fail several)
    reasons: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            for key in (r.get("failed_criteria") or "error").split(";"):
                reasons[key] = reasons.get(key, 0) + 1
    worst = sorted(rows, key=_worst_key)[:5]
    per_param = {}
    for name in param_names:
        vals = [r[name] for r in rows if isinstance(r.get(name), int | float)]
        if len(set(vals)) < 2:
            continue
        per_param[name] = _success_by_value(rows, name)
    return {
        "runs_planned": planned, "runs_finished": n, "successes": ok,
        "success_rate": ok / n if n else None,
        "task": task.id,
        "success_definition": {"task": task.id,
                               "thresholds": dataclasses.asdict(task.thresholds)},
        "failed_criteria": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        # each criterion on its own (not only the first one that failed), so a sweep
        # shows e.g. drifts held well but never handed back
        "criteria_pass_rate": _criteria_rates(rows),
        "hold_sideslip_rms_error_rad": _stats([r["hold_sideslip_rms_error_rad"] for r in rows]),
        "speed_rms_error_mps": _stats([r["speed_rms_error_mps"] for r in rows]),
        "success_by_parameter": per_param,
        "worst_runs": [{k: r.get(k) for k in ["run_id", "seed", *param_names, "success",
                                              "failure_reason", "hold_sideslip_rms_error_rad",
                                              "max_abs_sideslip_rad"]} for r in worst],
    }


def _criteria_rates(rows: list[dict]) -> dict | None:
    """Each verdict criterion's pass rate over the runs that were judged on it."""
    if not rows:
        return None
    counts: dict[str, list[int]] = {}
    for r in rows:
        for name, passed in (r.get("criteria") or {}).items():
            c = counts.setdefault(name, [0, 0])
            c[0] += bool(passed)
            c[1] += 1
    return {name: k / n for name, (k, n) in counts.items()}


def _success_by_value(rows: list[dict], name: str) -> list[dict]:
    """Success rate per distinct value (grids) or per quartile bin (Monte-Carlo)."""
    vals = np.array([r[name] for r in rows], dtype=float)
    ok = np.array([bool(r["success"]) for r in rows])
    distinct = np.unique(vals)
    if distinct.size <= 8:
        return [{"value": float(v), "runs": int((vals == v).sum()),
                 "success_rate": float(ok[vals == v].mean())} for v in distinct]
    edges = np.quantile(vals, [0, 0.25, 0.5, 0.75, 1.0])
    out = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:], strict=False)):
        sel = (vals >= lo) & ((vals <= hi) if i == 3 else (vals < hi))
        out.append({"low": float(lo), "high": float(hi), "runs": int(sel.sum()),
                    "success_rate": float(ok[sel].mean()) if sel.any() else None})
    return out


def _stats(values) -> dict | None:
    x = np.array([v for v in values if v is not None], dtype=float)
    if not x.size:
        return None
    return {"median": float(np.median(x)), "p90": float(np.quantile(x, 0.9)),
            "max": float(x.max())}
