"""Road changes and steadiness across plants: hold, spin, hand-back and the
5-95 % spread of the applied throttle and wheel in each held window.

    python benchmarks/study_road_changes.py DIR [DIR ...] [--markdown]

DIR is a `drift-testbed matrix` output folder (DIR/<scenario>/<plant>/) or a single
run folder (metrics.json + timeseries.csv). Steadiness is measured here as the
shared verdict (main b39825d) measures it: in each of metrics.json's hold_windows_s,
the 95th minus the 5th percentile of applied_throttle_pct and of applied_steer_rad. The
friction estimate's targets are printed next to the numbers: hold <= 0.05 rad, throttle
spread <= 25 %, wheel spread <= 2 rad, no spin, handed back.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

# the road each shipped scenario ends on, and when it changes (None: from the start)
ROADS = {"paper-drift-wet": (0.6, None), "paper-drift-friction-drop": (0.7, 18.0),
         "paper-drift-friction-rise": (1.2, 18.0)}
THROTTLE_SPREAD_PCT = 25.0
WHEEL_SPREAD_RAD = 2.0
HOLD_RAD = 0.05


def spreads(run: Path) -> dict:
    """The run's verdict numbers (see module docstring)."""
    m = json.loads((run / "metrics.json").read_text())
    with open(run / "timeseries.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time_s"]) for r in rows])
    thr = np.array([float(r["applied_throttle_pct"]) for r in rows])
    steer = np.array([float(r["applied_steer_rad"]) for r in rows])
    windows = []
    for lo, hi in m.get("hold_windows_s") or []:
        sel = (t >= lo) & (t <= hi)
        if sel.sum() < 2:
            continue
        windows.append({"window_s": [lo, hi],
                        "throttle_spread_pct": float(np.ptp(np.percentile(thr[sel], [5, 95]))),
                        "wheel_spread_rad": float(np.ptp(np.percentile(steer[sel], [5, 95])))})
    hold = m.get("hold_sideslip_rms_error_rad")
    friction = {}
    if "friction_rear" in rows[0] and m.get("activated_at_s") is not None and windows:
        mu = np.array([float(r["friction_rear"]) for r in rows])
        road, step = ROADS.get(m.get("scenario"), (1.0, None))
        start = m["activated_at_s"] if step is None else step
        end = min(windows[-1]["window_s"][1], t[-1])
        last = (t >= windows[-1]["window_s"][0]) & (t <= end)
        final = float(np.median(mu[last]))
        # converged: the first time after the start within 0.05 of the final value (the
        # effective friction moves a little with the request, so not "stays within")
        span = (t >= start) & (t <= end)
        near = np.nonzero(np.abs(mu[span] - final) <= 0.05)[0]
        conv = float(t[span][near[0]] - start) if len(near) else float("nan")
        friction = {"road": road, "estimate_final": final, "estimate_error": final - road,
                    "converged_after_s": conv, "from_s": start}
    thr_max = max((w["throttle_spread_pct"] for w in windows), default=float("nan"))
    wheel_max = max((w["wheel_spread_rad"] for w in windows), default=float("nan"))
    steady = bool(windows) and thr_max <= THROTTLE_SPREAD_PCT and wheel_max <= WHEEL_SPREAD_RAD
    ok = (not m.get("spun_out") and m.get("deactivated_at_s") is not None
          and hold is not None and hold <= HOLD_RAD and steady)
    quiet = m.get("activated_at_s") is None  # a scenario where the controller must stay off
    return {"scenario": m.get("scenario"), "plant": m.get("plant"), "spun_out": m.get("spun_out"),
            "quiet": quiet,
            "termination": m.get("termination"), "hold_rad": hold,
            "handed_back_s": m.get("deactivated_at_s"), "windows": windows,
            "throttle_spread_max_pct": thr_max, "wheel_spread_max_rad": wheel_max,
            "steady": steady, "meets_targets": ok, "friction": friction}


def run_folders(paths) -> list[Path]:
    out = []
    for p in paths:
        p = Path(p)
        out += sorted(q.parent for q in p.rglob("metrics.json")) if p.is_dir() else []
    return out


def fmt(x, spec=".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args()
    rows = [spreads(r) for r in run_folders(args.dirs)]
    print("| scenario | plant | spin | hold beta RMS | handed back | throttle 5-95 % per window "
          "| wheel 5-95 % per window | targets |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in sorted(rows, key=lambda r: (r["scenario"] or "", r["plant"] or "")):
        thr = " / ".join(f"{w['throttle_spread_pct']:.0f}" for w in r["windows"]) or "-"
        wh = " / ".join(f"{w['wheel_spread_rad']:.1f}" for w in r["windows"]) or "-"
        print(f"| {r['scenario']} | {r['plant']} | {'SPIN' if r['spun_out'] else 'no'} | "
              f"{fmt(r['hold_rad'])} | {fmt(r['handed_back_s'], '.2f')} | {thr} | {wh} | "
              f"{'quiet' if r['quiet'] else 'met' if r['meets_targets'] else 'NOT met'} |")
    drifts = [r for r in rows if not r["quiet"]]
    met = sum(r["meets_targets"] for r in drifts)
    print(f"\n{met} of {len(drifts)} drift runs meet the targets "
          f"({len(rows) - len(drifts)} quiet runs never activated)")
    est = [r for r in drifts if r["friction"]]
    if est:
        print("\n| scenario | plant | road mu | from | estimate (last held window) | "
              "converged to within 0.05 after |")
        print("| --- | --- | --- | --- | --- | --- |")
        for r in sorted(est, key=lambda r: (r["scenario"] or "", r["plant"] or "")):
            f = r["friction"]
            print(f"| {r['scenario']} | {r['plant']} | {f['road']:.2f} | {f['from_s']:.1f} s | "
                  f"{f['estimate_final']:.2f} | {f['converged_after_s']:.1f} s |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
