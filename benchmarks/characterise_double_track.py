"""Open-loop characterisation of the double-track plant: every figure of
docs/plants/double-track.md, printed (or as JSON), plus the plant's real-time factor.

    python benchmarks/characterise_double_track.py [--json] [--set FIELD=VALUE ...]
                                                   [--plot tyre_curves.png]

--set changes DoubleTrackPlantParams fields (e.g. --set friction_scale=0.8). Nothing
here uses a controller: the numbers describe the plant alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np

from drift_testbed.characterise import double_track as ch
from drift_testbed.characterise import manoeuvres, tyres
from drift_testbed.plants.double_track import DoubleTrackPlant, DoubleTrackPlantParams
from drift_testbed.plants.timing import plant_real_time_factor


def _params(pairs: list[str]) -> DoubleTrackPlantParams:
    fields = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        fields[key] = float(value)
    return DoubleTrackPlantParams(**fields)


def _round(value):
    if isinstance(value, float):
        return round(value, 4) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    return value


def _summary(obj, prefix: str = "") -> dict:
    """A result dataclass without its sample lists (and traces)."""
    return {prefix + f.name: _round(float(v) if isinstance(v, np.floating) else v)
            for f in dataclasses.fields(obj)
            if isinstance(v := getattr(obj, f.name), float | int | bool | str | None)}


def _with_rear(result: tuple) -> dict:
    """A (manoeuvre result, ch.RearAxle) pair as one flat summary."""
    return {**_summary(result[0]), **_summary(result[1], "rear_")}


def characterise(params: DoubleTrackPlantParams) -> tuple[dict, dict]:
    """(figures, samples for plotting: the ramp-steer sweeps by speed, "spin" the power
    oversteer)."""
    def plant() -> DoubleTrackPlant:
        return DoubleTrackPlant(params)

    out: dict = {"tyre_law": {a: _summary(c) for a, c in ch.tyre_curve(plant()).items()}}
    sweeps = {}
    for v in (10.0, 20.0, 25.0):
        s = tyres.lateral_sweep(plant(), v, wheelbase_m=plant().car.wheelbase_m)
        sweeps[v] = s
        out[f"ramp_steer_{v:.0f}mps"] = {"front": _summary(s.front), "rear": _summary(s.rear)}
    out["traction_sweep_10mps"] = _summary(ch.traction_sweep(plant()))
    for throttle in (100.0, 85.0):
        out[f"launch_{throttle:.0f}pct"] = _with_rear(ch.launch(plant(), 10.0, throttle))
    # the pedal squeezed to 100 % in 1 s instead of stamped on
    out["launch_ramp_100pctps"] = _with_rear(ch.launch(plant(), 10.0, 100.0, ramp_pctps=100.0))
    car = plant().car
    mu_g = min(car.mu_front, car.mu_rear) * car.gravity
    for v, top in ((20.0, 0.2), (10.0, 0.5)):
        out[f"max_lateral_accel_{v:.0f}mps"] = {
            **_summary(manoeuvres.max_lateral_accel(plant(), v, max_steer_rad=top)),
            "mu_g_mps2": _round(mu_g)}
    # past |beta| 1.2 rad for the plot's combined-slip points
    sweeps["spin"] = ch.power_oversteer(plant(), hold_s=1.5, spin_threshold_rad=0.6)[1].trace
    out["power_oversteer_15mps"] = _with_rear(ch.power_oversteer(plant()))
    out["same_turn_no_throttle"] = _with_rear(ch.power_oversteer(plant(), throttle_pct=0.0))
    plant_real_time_factor("double-track", 1.0, params)  # warm-up
    out["plant_real_time_factor"] = round(plant_real_time_factor("double-track", 20.0, params), 1)
    return out, sweeps


def _plot(path: str, params: DoubleTrackPlantParams, sweeps: dict) -> None:
    import matplotlib.pyplot as plt

    p = DoubleTrackPlant(params)
    law = ch.tyre_curve(p)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, axle in zip(axes, ("front", "rear"), strict=True):
        alpha = np.linspace(0.0, 0.8, 400)
        curve = ch.pure_lateral_force(p, axle, alpha)
        ax.plot(alpha, curve / 1e3, "k-", lw=2, label="tyre law, static load")
        stiff = law[axle].cornering_stiffness_npr
        ax.plot(alpha[alpha < 0.1], stiff * alpha[alpha < 0.1] / 1e3, "k:", label="Table I C")
        for v, s in sweeps.items():
            if v == "spin":
                if axle == "rear":
                    ax.plot(s.slip_angle_rad, np.array(s.lateral_force_n) / 1e3,
                            "x", ms=4, label="power oversteer 15 m/s (combined slip)")
                continue
            a = getattr(s, axle)
            ax.plot(a.slip_angle_rad, np.array(a.lateral_force_n) / 1e3, ".", ms=3,
                    label=f"ramp steer {v:.0f} m/s")
        ax.set_title(f"{axle} axle")
        ax.set_xlabel("slip angle (rad)")
        ax.set_ylabel("lateral force (kN)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="a DoubleTrackPlantParams field")
    parser.add_argument("--plot", metavar="PNG", help="write tyre curves to this file")
    args = parser.parse_args(argv)
    params = _params(args.set)
    out, sweeps = characterise(params)
    if args.plot:
        _plot(args.plot, params, sweeps)
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        for name, value in out.items():
            print(f"{name}: {json.dumps(value)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
