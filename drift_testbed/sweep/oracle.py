"""Mismatch attribution (`sweep --oracle`): each failed draw is run again with the
controller's model told the truth about the draw's perturbations that it can represent
(perturbations.oracle_overrides). The failure is then

- "mismatch": the oracle run passes: knowing the parameters would have saved it;
- "structural": the oracle fails as well: what the model cannot represent (the plant's own
  tyres and dynamics, per-axle friction, noise, latency, the steering actuator) or a car
  that cannot do the drift at all (e.g. a rear that grips too well to power-oversteer);
- "unattributed": none of the draw's perturbations has a model counterpart (no oracle).
"""

from __future__ import annotations

import dataclasses

from drift_testbed.plants.perturbations import oracle_overrides
from drift_testbed.sweep.plan import RunPlan, run_id_of

CLASSES = ("mismatch", "structural", "unattributed")


def oracle_plans(plans: list[RunPlan], rows: list[dict], scenario_text: str, spec,
                 vehicle) -> list[RunPlan]:
    """One oracle run per failed draw that has a model counterpart (same seed and plant
    overrides, the [vehicle] fields told), in the draws' order."""
    failed = {r["run_id"] for r in rows if not r["success"] and not r.get("error")}
    out = []
    for p in plans:
        if p.run_id not in failed:
            continue
        told = oracle_overrides(p.params, spec, vehicle)
        if not told:
            continue
        ov = (*p.overrides, *told)
        out.append(dataclasses.replace(p, run_id=run_id_of(p.index, scenario_text, ov,
                                                                spec.name, "oracle"),
                                       overrides=ov))
    return out


def attribute(rows: list[dict], plans: list[RunPlan], oracle: list[RunPlan],
              oracle_rows: list[dict]) -> None:
    """Adds oracle_success and failure_class to each row (in place): "" for a success."""
    by_index = {p.index: p for p in oracle}
    result = {r["run_id"]: r for r in oracle_rows}
    index_of = {p.run_id: p.index for p in plans}
    for r in rows:
        r["oracle_success"], r["failure_class"] = None, ""
        if r["success"] or r.get("error"):
            continue
        o = by_index.get(index_of.get(r["run_id"]))
        if o is None:
            r["failure_class"] = "unattributed"
        elif o.run_id in result:
            ok = bool(result[o.run_id]["success"])
            r["oracle_success"] = ok
            r["failure_class"] = "mismatch" if ok else "structural"


def summary(rows: list[dict]) -> dict:
    """Counts of the failure classes, and the success rate with mismatch forgiven."""
    n = len(rows)
    counts = {c: sum(r.get("failure_class") == c for r in rows) for c in CLASSES}
    ok = sum(bool(r["success"]) for r in rows)
    return {"failures": n - ok, **counts,
            "oracle_success_rate": (ok + counts["mismatch"]) / n if n else None}
