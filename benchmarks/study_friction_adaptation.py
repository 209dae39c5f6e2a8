"""Friction adaptation across plants: does the online mu estimate help, and how fast does
it follow a friction step mid-drift?

    python benchmarks/study_friction_adaptation.py [--out DIR] [--step-time S] [--scale F]

For every registered built-in plant, paper-drift four times: adaptation off / on
([estimator] friction_adaptation), the road as is / a friction step to `scale` at
`step_time` ([plant] friction_step_time_s, friction_step_scale; both axles). Prints a
table (termination, hold beta RMS, hand-back) and writes DIR/friction_adaptation.png:
the estimated mu_front, mu_rear against time with the step marked, and
DIR/friction_adaptation.json with the numbers.

"Converged" in the table: the first time after the step at which the rear estimate
has moved half of the way from its value just before the step to the end value of the
run (the estimate is an effective friction, docs/design-choices.md, so its end value, not the
road's, is the reference).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")

PLANTS = ("single-track", "mujoco", "double-track", "commonroad")


def one(plant: str, adaptation: bool, step_time: float, scale: float) -> dict:
    from drift_testbed.runs.drift import run_drift
    from drift_testbed.scenario import load

    sets = [f"estimator.friction_adaptation={'true' if adaptation else 'false'}"]
    if scale != 1.0:
        sets += [f"plant.friction_step_time_s={step_time}", f"plant.friction_step_scale={scale}"]
    res = run_drift(load("paper-drift", sets, plant=plant))
    col = res.recorder.column
    m = res.metrics
    return {"plant": plant, "adaptation": adaptation, "scale": scale,
            "termination": m["termination"], "hold_rad": m["hold_sideslip_rms_error_rad"],
            "handed_back_s": m["deactivated_at_s"],
            "time_s": col("time_s")[::10].tolist(),
            "mu_front": col("friction_front")[::10].tolist(),
            "mu_rear": col("friction_rear")[::10].tolist()}


def half_way_s(row: dict, step_time: float) -> float | None:
    t, mu = np.array(row["time_s"]), np.array(row["mu_rear"])
    before = mu[np.searchsorted(t, step_time) - 1]
    end = mu[-1]
    if abs(end - before) < 0.02:
        return None
    moved = np.nonzero((t > step_time) & (np.abs(mu - before) >= 0.5 * abs(end - before)))[0]
    return float(t[moved[0]] - step_time) if len(moved) else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/friction-adaptation"))
    ap.add_argument("--step-time", type=float, default=20.0)
    ap.add_argument("--scale", type=float, default=0.8)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    print("| plant | adaptation | road | termination | hold beta RMS | handed back | "
          "rear estimate half-way after the step |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for plant in PLANTS:
        for adaptation in (False, True):
            for scale in (1.0, args.scale):
                row = one(plant, adaptation, args.step_time, scale)
                rows.append(row)
                hw = half_way_s(row, args.step_time) if adaptation and scale != 1.0 else None
                hold = row["hold_rad"]
                road = f"mu x {scale:.2f} at {args.step_time:.0f} s" if scale != 1 else "as is"
                back = "-" if row["handed_back_s"] is None else f"{row['handed_back_s']:.2f} s"
                print(f"| {plant} | {'on' if adaptation else 'off'} | {road}"
                      f" | {row['termination']} | "
                      f"{'-' if hold is None or hold != hold else f'{hold:.3f} rad'} | "
                      f"{back} | {'-' if hw is None else f'{hw:.2f} s'} |",
                      flush=True)
    (args.out / "friction_adaptation.json").write_text(json.dumps(rows))
    plot(rows, args)


def plot(rows: list[dict], args) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PLANTS), 1, figsize=(9, 2.2 * len(PLANTS)), sharex=True)
    for ax, plant in zip(axes, PLANTS, strict=True):
        for row in rows:
            if row["plant"] != plant or not row["adaptation"]:
                continue
            style = "-" if row["scale"] != 1.0 else ":"
            label = "step" if row["scale"] != 1.0 else "no step"
            ax.plot(row["time_s"], row["mu_rear"], style, color="tab:red",
                    label=f"mu_rear ({label})")
            ax.plot(row["time_s"], row["mu_front"], style, color="tab:blue",
                    label=f"mu_front ({label})")
        ax.axvline(args.step_time, color="k", lw=0.8)
        ax.axhline(1.0, color="grey", lw=0.5)
        ax.axhline(args.scale, color="grey", lw=0.5, ls="--")
        ax.set_ylabel("mu estimate")
        ax.set_title(f"{plant}: road friction x {args.scale} at {args.step_time:.0f} s "
                     "(solid) / unchanged (dotted)", fontsize=9)
        ax.set_ylim(0.4, 1.6)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(args.out / "friction_adaptation.png", dpi=110)
    print(f"wrote {args.out / 'friction_adaptation.png'}")


if __name__ == "__main__":
    main()
