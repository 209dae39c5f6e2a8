"""Characterisation of the `commonroad` plant (open loop, scripted inputs, no controller).

    python benchmarks/commonroad_check.py [--quick] [--set FIELD=VALUE ...] [--out FILE.json]

Prints (and optionally writes) one JSON document with the figures quoted in
docs/plants/commonroad.md:
- launch: 0-100 km/h, heading and lateral drift at 100 km/h, peak rear slip ratio;
- rear side force under drive: straight line at full throttle with the stock tyre and
  with r_vy1 = 0, and the package's tyre function at zero slip angle;
- tyre sweeps at 10 / 20 / 25 m/s (slow ramp steer at constant speed): axle
  cornering stiffness, peak lateral force and slip angle reached on the car, plus the
  pure-slip curves of the package's tyre at the static loads (peak slip angle / ratio);
- maximum steady lateral acceleration (ramp steer at 20 m/s);
- power oversteer: steady left / right turn at 15 m/s, then full throttle; the time to
  |beta| > 0.5 rad, for the chosen settings and for the stock CoG height / tyre;
- real-time factor of the plant alone (1 kHz, the MuJoCo benchmark's inputs).

The launch, the tyre sweeps, the cornering limit and power oversteer are the
manoeuvres of `drift-testbed plant-check` (drift_testbed/characterise/manoeuvres.py and
tyres.py: Plant API and wheel_data() only), so the numbers describe the plant alone
and compare with every other plant's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np
from vehiclemodels.utils import tire_model

from controller.errors import StateError
from drift_testbed.characterise import manoeuvres, tyres
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.commonroad import (
    CommonRoadPlant,
    CommonRoadPlantParams,
    package_params,
)
from drift_testbed.plants.timing import plant_real_time_factor

SPIN_RAD = 0.5


# --- launch and the rear side force ------------------------------------------------
def launch(plant, duration_s: float = 15.0) -> dict:
    """Full throttle from rest, steering straight (manoeuvres.launch over the whole
    duration), with the rear axle's peak slip ratio and F_x / F_z."""
    rear = manoeuvres.AxleTrace("rear")
    result = manoeuvres.launch(plant, duration_s, stop_at_100=False, observe=rear)
    fx_over_fz = np.array(rear.longitudinal_force_n) / np.array(rear.normal_load_n)
    return {**dataclasses.asdict(result), "speed_at_end_mps": plant.speed_mps(),
            "peak_rear_slip_ratio": max(rear.slip_ratio),
            "peak_rear_fx_over_fz": float(fx_over_fz.max())}


def straight_side_force(plant, speed_mps: float = 10.0, duration_s: float = 2.0) -> dict:
    """Straight line at full throttle from speed_mps, wheel straight.

    The rear axle's lateral force, slip angle, slip and load (means over 20-200 ms),
    the share of that force the tyre makes at zero slip angle with this slip and load
    (the package's tyre function), and where the car is after duration_s. On the free
    car the total force stays ~0: the rear axle side-slips until its cornering force
    balances the zero-slip-angle part, and the car yaws."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    plant.apply(0.0, 100.0)
    early = []
    for k in range(int(round(duration_s / 0.001))):
        plant.step(1)
        if k < 200:
            w = plant.wheel_data()
            early.append((w.lateral_force_n[1], w.slip_ratio[1], w.slip_angle_rad[1],
                          w.normal_load_n[1]))
    e = np.mean(np.array(early[20:]), axis=0)  # after the first 20 ms of wheel spin-up
    ax = plant.axle_state()
    t = plant.p.tire
    s_r, fz_r = float(ax.slip[1]), float(ax.normal_load_n[1])
    fy0, mu_y = tire_model.formula_lateral(0.0, 0, fz_r, t)
    at_zero_alpha = tire_model.formula_lateral_comb(s_r, 0.0, 0, mu_y, fz_r, fy0, t)
    return {"rear_force_at_zero_slip_angle_n": at_zero_alpha,
            "at_package_slip_s": s_r, "at_load_n": fz_r,
            "rear_lateral_force_n": float(e[0]), "rear_slip_ratio": float(e[1]),
            "rear_slip_angle_rad": float(e[2]), "rear_normal_load_n": float(e[3]),
            "yaw_rate_after_radps": plant.yaw_rate_radps(),
            "heading_after_rad": plant.heading_rad(),
            "lateral_offset_after_m": float(plant.position_m()[1]),
            "after_s": duration_s}


def tyre_function_side_force(params: CommonRoadPlantParams, load_n: float) -> dict:
    """The package's combined-slip lateral force at zero slip angle against slip s."""
    out = {}
    for keep in (True, False):
        p = package_params(dataclasses.replace(params, tyre_mirror_symmetric=not keep))
        rows = []
        for s in (0.0, -0.02, -0.05, -0.1, -0.2, 0.1):
            fy0, mu_y = tire_model.formula_lateral(0.0, 0, load_n, p.tire)
            fy = tire_model.formula_lateral_comb(s, 0.0, 0, mu_y, load_n, fy0, p.tire)
            rows.append({"package_slip_s": s, "lateral_force_n": fy})
        out["stock_tyre" if keep else "mirror_symmetric"] = rows
    return out


# --- tyre sweeps ---------------------------------------------------------------------
def tyre_sweep(plant, speed_mps: float, steer_rate_radps: float,
               max_steer_rad: float) -> dict:
    """tyres.lateral_sweep (plant-check's ramp steer) at this rate and range, with the
    slope through the origin for alpha <= 0.02 rad as well."""
    sweep = tyres.lateral_sweep(plant, speed_mps, max_steer_rad=max_steer_rad,
                                steer_rate_radps=steer_rate_radps)
    out = {"speed_mps": speed_mps, "ended_at_steer_rad": steer_rate_radps * plant.time_s}
    for axle in ("front", "rear"):
        c = getattr(sweep, axle)
        alpha, force = np.array(c.slip_angle_rad), np.array(c.lateral_force_n)
        small = (alpha > 0) & (alpha <= 0.02)
        out[axle] = {"cornering_stiffness_npr": c.cornering_stiffness_npr,
                     "cornering_stiffness_small_angle_npr": float(
                         np.sum(alpha[small] * force[small]) / np.sum(alpha[small] ** 2))
                     if small.any() else math.nan,
                     "peak_force_reached_n": c.peak_force_n,
                     "slip_angle_at_peak_rad": c.peak_slip_angle_rad,
                     "reached_peak": c.reached_peak,
                     "max_slip_angle_rad": float(alpha.max()),
                     "normal_load_at_start_n": c.static_load_n}
    return out


def pure_tyre_curves(plant) -> dict:
    """Pure-slip curves of the plant's tyre (package functions) at the static axle loads."""
    p = plant.p
    g = 9.81
    loads = {"front": p.m * g * p.b / (p.a + p.b), "rear": p.m * g * p.a / (p.a + p.b)}
    alphas = np.linspace(0.0, 0.4, 4001)
    slips = np.linspace(0.0, 1.0, 10001)
    out = {}
    for axle, fz in loads.items():
        fy = np.array([-tire_model.formula_lateral(a, 0, fz, p.tire)[0] for a in alphas])
        fx = np.array([tire_model.formula_longitudinal(-s, 0, fz, p.tire) for s in slips])
        i, j = int(np.argmax(fy)), int(np.argmax(fx))
        out[axle] = {"static_load_n": fz,
                     "cornering_stiffness_npr": float(np.polyfit(alphas[1:11], fy[1:11], 1)[0]),
                     "peak_lateral_force_n": float(fy[i]), "peak_slip_angle_rad": float(alphas[i]),
                     "peak_longitudinal_force_n": float(fx[j]),
                     "peak_slip_ratio": float(slips[j]),
                     "lateral_force_at_0p4_rad_n": float(fy[-1]),
                     "longitudinal_force_at_slip_1_n": float(fx[-1])}
    return out


# --- cornering limit and power oversteer ----------------------------------------------
def max_lateral_accel(plant) -> dict:
    """manoeuvres.max_lateral_accel: ramp steer at 20 m/s, 0.01 rad/s to 0.12 rad."""
    return dataclasses.asdict(manoeuvres.max_lateral_accel(plant))


def power_oversteer(plant, steer_rad: float = 0.09, throttle_pct: float = 100.0) -> dict:
    """manoeuvres.power_oversteer at 15 m/s: steady turn, then the throttle step with the
    wheel held; time to |beta| > SPIN_RAD."""
    try:
        r = manoeuvres.power_oversteer(plant, steer_rad=steer_rad, throttle_pct=throttle_pct,
                                       spin_threshold_rad=SPIN_RAD,
                                       mu=tyres.plant_mu(plant, "rear"))
    except StateError as exc:  # the plant stops at |beta| = pi/2 (or the turn is too much)
        return {"steer_rad": steer_rad, "lateral_accel_before_mps2": math.nan,
                "max_abs_sideslip_rad": math.nan, "spun": None, "time_to_spin_s": math.nan,
                "plant_stopped": str(exc)}
    return {"steer_rad": steer_rad, **dataclasses.asdict(r), "plant_stopped": None}


def power_oversteer_choices(base: CommonRoadPlantParams,
                            steers=(0.12, 0.09, -0.09, 0.06)) -> list:
    """Time to |beta| > 0.5 rad for the CoG-height / tyre choices of the docs (15 m/s;
    steer 0.12 / 0.09 / 0.06 rad are ~0.89 / 0.72 / 0.5 g turns)."""
    rows = []
    for mu in (0.0, 1.0):
        for h in (0.614, 0.55, 0.5):
            for keep in (True, False):
                params = dataclasses.replace(base, tyre_mu=mu, cog_height_m=h,
                                             tyre_mirror_symmetric=not keep)
                plant = CommonRoadPlant(params)
                for steer in steers:
                    r = power_oversteer(plant, steer_rad=steer)
                    rows.append({"tyre_mu": "stock" if mu == 0 else mu, "cog_height_m": h,
                                 "tyre_mirror_symmetric": not keep, "steer_rad": steer,
                                 "lateral_accel_before_mps2": r["lateral_accel_before_mps2"],
                                 "time_to_spin_s": r["time_to_spin_s"],
                                 "max_abs_sideslip_rad": r["max_abs_sideslip_rad"]})
    return rows


def characterise(params: CommonRoadPlantParams | None = None, quick: bool = False) -> dict:
    params = CommonRoadPlantParams() if params is None else params
    plant = CommonRoadPlant(params)
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    say("launch")
    out = {"params": dataclasses.asdict(params), "launch": launch(plant)}
    say("rear side force under drive")
    out["straight_side_force"] = {
        "chosen": straight_side_force(plant),
        "stock_tyre": straight_side_force(CommonRoadPlant(
            dataclasses.replace(params, tyre_mirror_symmetric=False))),
    }
    out["tyre_function_side_force_at_rear_static_load"] = tyre_function_side_force(
        params, plant.p.m * 9.81 * plant.p.a / (plant.p.a + plant.p.b))
    out["pure_tyre_curves"] = pure_tyre_curves(plant)
    say("tyre sweeps")
    sweeps = [(10.0, 0.02, 0.45), (20.0, 0.01, 0.25), (25.0, 0.01, 0.2)]
    out["tyre_sweeps"] = [tyre_sweep(plant, *s) for s in (sweeps[1:2] if quick else sweeps)]
    say("max lateral acceleration")
    out["cornering"] = max_lateral_accel(plant)
    say("power oversteer")
    out["power_oversteer"] = power_oversteer(plant)
    out["power_oversteer_right"] = power_oversteer(plant, steer_rad=-0.09)
    out["same_turn_without_throttle"] = power_oversteer(plant, throttle_pct=0.0)
    if not quick:
        say("power oversteer for the CoG-height / tyre choices")
        out["power_oversteer_choices"] = power_oversteer_choices(params)
    say("real-time factor")
    plant_real_time_factor("commonroad", 1.0, params)  # warm-up
    out["plant_real_time_factor"] = plant_real_time_factor("commonroad",
                                                           5.0 if quick else 20.0, params)
    return out


def _parse_set(items) -> dict:
    fields = {f.name: f.type for f in dataclasses.fields(CommonRoadPlantParams)}
    out = {}
    for item in items:
        key, _, text = item.partition("=")
        if key not in fields:
            raise SystemExit(f"unknown field {key!r} (known: {', '.join(fields)})")
        out[key] = {"true": True, "false": False}.get(text.lower(), None)
        if out[key] is None:
            out[key] = float(text)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one tyre sweep, no choice matrix")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    params = CommonRoadPlantParams(**_parse_set(args.set))
    text = json.dumps(characterise(params, quick=args.quick), indent=2,
                      default=lambda v: None)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
