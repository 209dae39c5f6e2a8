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

The manoeuvres use only the Plant API and wheel_data() (plus the plant's motor map
for the speed-hold feed-forward), so the numbers describe the plant alone. The
definitions follow drift_testbed/plants/mujoco/characterise.py where both exist.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np
from vehiclemodels.utils import tire_model

from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.commonroad import (
    CommonRoadPlant,
    CommonRoadPlantParams,
    package_params,
)
from drift_testbed.plants.timing import plant_real_time_factor

KMH_100_MPS = 100.0 / 3.6
SPIN_RAD = 0.5


def _speed_hold(plant, v_ref: float) -> float:
    """Throttle that holds the speed: drag feed-forward + P on the speed error."""
    v = plant.speed_mps()
    par = plant.params
    drag = 0.5 * par.air_density_kgpm3 * par.drag_area_m2 * v * v
    ff = plant.motor.throttle_for_force(drag, max(v, 1.0))
    return float(np.clip(ff + 40.0 * (v_ref - v), -100.0, 100.0))


# --- launch and the rear side force ------------------------------------------------
def launch(plant, duration_s: float = 15.0) -> dict:
    """Full throttle from rest, steering straight."""
    plant.reset(PlanarState(speed_mps=0.0))
    plant.apply(0.0, 100.0)
    t100 = math.nan
    at100 = {}
    kappa_peak, fx_over_fz_peak = 0.0, 0.0
    for _ in range(int(round(duration_s / 0.01))):
        plant.step(10)
        w = plant.wheel_data()
        kappa_peak = max(kappa_peak, float(w.slip_ratio[1]))
        fx_over_fz_peak = max(fx_over_fz_peak,
                              float(w.longitudinal_force_n[1] / w.normal_load_n[1]))
        if math.isnan(t100) and plant.speed_mps() >= KMH_100_MPS:
            t100 = plant.time_s
            at100 = {"heading_change_rad": plant.heading_rad(),
                     "lateral_drift_m": float(plant.position_m()[1])}
    return {"zero_to_100_kmh_s": t100, **at100,
            "speed_at_end_mps": plant.speed_mps(), "duration_s": plant.time_s,
            "peak_rear_slip_ratio": kappa_peak, "peak_rear_fx_over_fz": fx_over_fz_peak}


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
def _fit(alpha: np.ndarray, force: np.ndarray) -> dict:
    peak_i = int(np.argmax(force))
    peak = float(force[peak_i])
    lin = (alpha > 0) & (force > 0) & (force <= 0.5 * peak)
    small = (alpha > 0) & (alpha <= 0.02)
    def slope(mask):
        return float(np.sum(alpha[mask] * force[mask]) / np.sum(alpha[mask] ** 2)) \
            if mask.any() else math.nan
    return {"cornering_stiffness_npr": slope(lin),
            "cornering_stiffness_small_angle_npr": slope(small),
            "peak_force_reached_n": peak, "slip_angle_at_peak_rad": float(alpha[peak_i]),
            "max_slip_angle_rad": float(alpha.max())}


def tyre_sweep(plant, speed_mps: float, steer_rate_radps: float,
               max_steer_rad: float) -> dict:
    """Axle F_y against slip angle from a slow ramp steer at constant speed (0.1 s
    averages of wheel_data); ends at max_steer_rad or when |beta| > 0.5 rad."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    rows = []
    for _ in range(int(round(max_steer_rad / steer_rate_radps / 0.1))):
        acc = np.zeros(6)
        for _ in range(10):
            plant.apply(steer_rate_radps * plant.time_s, _speed_hold(plant, speed_mps))
            plant.step(10)
            w = plant.wheel_data()
            acc += [*w.slip_angle_rad, *w.lateral_force_n, *w.normal_load_n]
        rows.append(acc / 10.0)
        if abs(plant.sideslip_rad()) > SPIN_RAD:
            break
    rows = np.array(rows)
    out = {"speed_mps": speed_mps, "ended_at_steer_rad": steer_rate_radps * plant.time_s}
    for k, axle in enumerate(("front", "rear")):
        out[axle] = {**_fit(rows[:, k], rows[:, 2 + k]),
                     "normal_load_at_start_n": float(rows[0, 4 + k])}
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
def max_lateral_accel(plant, speed_mps: float = 20.0, steer_rate_radps: float = 0.01,
                      max_steer_rad: float = 0.12) -> dict:
    """Ramp steer at constant speed; the best 0.2 s average of V r before |beta| > 0.3."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    window, best, steer_best = [], 0.0, 0.0
    for _ in range(int(round(max_steer_rad / steer_rate_radps / 0.01))):
        delta = steer_rate_radps * plant.time_s
        plant.apply(delta, _speed_hold(plant, speed_mps))
        plant.step(10)
        window = (window + [plant.speed_mps() * plant.yaw_rate_radps()])[-20:]
        if np.mean(window) > best:
            best, steer_best = float(np.mean(window)), delta
        if abs(plant.sideslip_rad()) > 0.3:
            break
    return {"speed_mps": speed_mps, "max_lateral_accel_mps2": best,
            "steer_at_max_rad": steer_best}


def power_oversteer(plant, speed_mps: float = 15.0, steer_rad: float = 0.09,
                    throttle_pct: float = 100.0, settle_s: float = 3.0,
                    hold_s: float = 3.0) -> dict:
    """Steady turn at speed_mps (speed held), then the throttle step with the wheel held
    (drift_testbed.plants.mujoco.characterise.power_oversteer's manoeuvre)."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    for _ in range(int(round(settle_s / 0.01))):
        plant.apply(steer_rad, _speed_hold(plant, speed_mps))
        try:
            plant.step(10)
        except Exception as exc:  # the turn itself is beyond the limit
            return {"steer_rad": steer_rad, "lateral_accel_before_mps2": math.nan,
                    "max_abs_sideslip_rad": math.nan, "spun": None, "time_to_spin_s": math.nan,
                    "plant_stopped": f"before the throttle step: {exc}"}
    ay = plant.speed_mps() * plant.yaw_rate_radps()
    t0 = plant.time_s
    beta_max, t_spin, stopped = 0.0, math.nan, None
    plant.apply(steer_rad, throttle_pct)
    try:
        for _ in range(int(round(hold_s / 0.01))):
            plant.step(10)
            beta_max = max(beta_max, abs(plant.sideslip_rad()))
            if math.isnan(t_spin) and beta_max > SPIN_RAD:
                t_spin = plant.time_s - t0
    except Exception as exc:  # the plant stops at |beta| = pi/2: the car has spun
        stopped = str(exc)
    return {"steer_rad": steer_rad, "lateral_accel_before_mps2": ay,
            "max_abs_sideslip_rad": beta_max, "spun": beta_max > SPIN_RAD,
            "time_to_spin_s": t_spin, "plant_stopped": stopped}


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
