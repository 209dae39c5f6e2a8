"""`drift-testbed plant-check`: one characterisation for every plant, as JSON and one plot.

plants.NAME of the JSON (NAME: the plant name, or NAME:FIELD=VALUE,... for a variant):

- cornering_stiffness_front_npr, cornering_stiffness_rear_npr (N/rad): {speed in m/s as
  a string: C} (tyres.py); cornering_stiffness_target_npr: the controller's (Table I);
- peak_slip_angle_front_rad, peak_lateral_force_front_n, peak_over_mu_fz_front: the
  20 m/s ramp steer; the same for _rear from a 20 m/s ramp steer with 30 % more front
  grip, so that the rear saturates (rear_peak_reached says whether it did;
  rear_peak_sweep is "nominal" for a plant that refuses a front-only grip change);
- peak_slip_ratio, peak_longitudinal_force_over_load: the driven axle in the throttle
  and regen ramps (null for plants without wheel speeds);
- max_lateral_accel_mps2: ramp steer at 20 m/s;
- accel_0_100_s: full-throttle launch (launch_start_speed_mps > 0: a plant singular at
  rest started there, the time from rest extrapolated);
- power_oversteer_time_s: 15 m/s, 0.09 rad steady turn, then 100 %: time to
  abs(beta) > 0.5 rad (null: no spin within 3 s); combined_slip_max_force_over_mu_fz:
  the largest wheel force / (mu F_z) after that throttle step (friction circle);
- contact_coverage_min (plants with contact coverage): the least share of plant steps on
  which any tyre touched the road, over all these manoeuvres.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.vehicle import VehicleParams
from drift_testbed.characterise import manoeuvres, tyres
from drift_testbed.characterise.manoeuvres import Progress, quiet
from drift_testbed.config import build, parse_override
from drift_testbed.outputs import write_json
from drift_testbed.plants.api import Plant
from drift_testbed.plants.registry import get_plant_spec
from drift_testbed.viz import pyplot

STIFFNESS_SPEEDS_MPS = (8.0, 10.0, 20.0, 25.0, 30.0)
PEAK_SPEED_MPS = 20.0


@dataclasses.dataclass
class Characterisation:
    label: str
    summary: dict  # the JSON block plants.<label>
    lateral: dict[float, tyres.LateralSweep]
    rear_peak: tyres.LateralSweep | None
    longitudinal: tyres.LongitudinalCurve | None


def parse_plant(text: str, overrides: list[str] | None = None):
    """'NAME' or 'NAME:FIELD=VALUE,FIELD=VALUE' (+ `--set` items) -> (spec, params)."""
    name, _, rest = text.partition(":")
    spec = get_plant_spec(name)
    values = {}
    for item in [i for i in rest.split(",") if i] + list(overrides or []):
        keys, value = parse_override(item, f"--plant {name}:", "FIELD=VALUE")
        if len(keys) != 1:
            raise ConfigError(f"plant-check {text!r}: {item!r} should be FIELD=VALUE")
        values[keys[0]] = value
    return spec, build(spec.params_class, values, f"plant {name!r}")


def check_plant(text: str, overrides: list[str] | None = None):
    """parse_plant, and a plant whose tyres can be measured (wheel data): ConfigError
    otherwise, before anything is built or measured."""
    spec, params = parse_plant(text, overrides)
    if not spec.capabilities.wheel_data:
        raise ConfigError(f"plant {spec.name!r} has no wheel data: its tyres cannot be measured")
    return spec, params


def _min_coverage(plant: Plant, current: float) -> float:
    if not plant.capabilities.contact_coverage:
        return current
    return min(current, min(plant.contact_coverage().values()))


def characterise(text: str, overrides: list[str] | None = None, *,
                 vehicle: VehicleParams | None = None,
                 speeds: tuple[float, ...] = STIFFNESS_SPEEDS_MPS,
                 progress: Progress = quiet) -> Characterisation:
    """Every measurement of the module docstring on plant `text` (see parse_plant)."""
    vehicle = vehicle or VehicleParams()
    spec, params = check_plant(text, overrides)
    plant = spec.build(params, vehicle=vehicle)
    L = vehicle.wheelbase_m
    cov = math.inf
    lateral = {}
    for v in speeds:
        progress(f"{text}: tyre sweep at {v:g} m/s")
        lateral[v] = tyres.lateral_sweep(plant, v, wheelbase_m=L, progress=progress)
        cov = _min_coverage(plant, cov)
    rear_peak = None
    try:
        rear_params = tyres.rear_sweep_params(params)
    except ConfigError as exc:  # a plant with one mu for both axles refuses the variant
        progress(f"{text}: rear peak from the nominal ramp steer ({exc})")
        rear_params = None
    if rear_params is not None:
        progress(f"{text}: rear-axle sweep at {PEAK_SPEED_MPS:g} m/s, front grip x 1.3")
        rear_plant = spec.build(rear_params, vehicle=vehicle)
        rear_peak = tyres.lateral_sweep(rear_plant, PEAK_SPEED_MPS, wheelbase_m=L)
        cov = _min_coverage(rear_plant, cov)
    longitudinal = tyres.longitudinal_sweep(plant, progress=progress)
    cov = _min_coverage(plant, cov)
    progress(f"{text}: launch")
    launch = manoeuvres.launch(plant, progress=progress)
    cov = _min_coverage(plant, cov)
    progress(f"{text}: ramp steer at 20 m/s")
    corner = manoeuvres.max_lateral_accel(plant, 20.0, progress=progress)
    cov = _min_coverage(plant, cov)
    progress(f"{text}: power oversteer")
    spin = manoeuvres.power_oversteer(plant, mu=tyres.plant_mu(plant, "rear",
                                                               vehicle.friction_coefficient))
    cov = _min_coverage(plant, cov)

    peak_sweep = lateral.get(PEAK_SPEED_MPS) or tyres.lateral_sweep(plant, PEAK_SPEED_MPS,
                                                                    wheelbase_m=L)
    front = peak_sweep.front
    rear = (rear_peak or peak_sweep).rear
    has_slip = longitudinal is not None and math.isfinite(longitudinal.peak_slip_ratio)
    summary = {
        "plant": spec.name,
        "label": plant.label,
        "cornering_stiffness_front_npr": {f"{v:g}": s.front.cornering_stiffness_npr
                                          for v, s in lateral.items()},
        "cornering_stiffness_rear_npr": {f"{v:g}": s.rear.cornering_stiffness_npr
                                         for v, s in lateral.items()},
        "cornering_stiffness_target_npr": {"front": vehicle.front_cornering_stiffness_npr,
                                           "rear": vehicle.rear_cornering_stiffness_npr},
        "peak_slip_angle_front_rad": front.peak_slip_angle_rad,
        "peak_lateral_force_front_n": front.peak_force_n,
        "peak_over_mu_fz_front": front.peak_over_mu_fz,
        "peak_slip_angle_rear_rad": rear.peak_slip_angle_rad,
        "peak_lateral_force_rear_n": rear.peak_force_n,
        "peak_over_mu_fz_rear": rear.peak_over_mu_fz,
        "rear_peak_reached": rear.reached_peak,
        "rear_peak_sweep": "front grip x 1.3" if rear_peak is not None else "nominal",
        "peak_slip_ratio": longitudinal.peak_slip_ratio if has_slip else None,
        "peak_longitudinal_force_over_load": (longitudinal.peak_force_over_load
                                              if has_slip else None),
        "max_lateral_accel_mps2": corner.max_lateral_accel_mps2,
        "accel_0_100_s": launch.zero_to_100_kmh_s,
        "launch_start_speed_mps": launch.start_speed_mps,
        "power_oversteer_time_s": spin.time_to_spin_s,
        "combined_slip_max_force_over_mu_fz": spin.max_force_over_mu_fz,
    }
    if plant.capabilities.contact_coverage:
        summary["contact_coverage_min"] = cov
    return Characterisation(text, summary, lateral, rear_peak, longitudinal)


# --- plot ----------------------------------------------------------------------------------
def plot_tyre_overlay(results: list[Characterisation], path: Path,
                      vehicle: VehicleParams | None = None,
                      speed_mps: float = PEAK_SPEED_MPS) -> None:
    """Axle lateral force (front, rear) and driven-axle F_x / F_z of every plant, on the
    paper's Fiala curves at static load."""
    plt = pyplot()

    vehicle = vehicle or VehicleParams()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    alpha = np.linspace(0.0, 0.5, 300)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, axle, c, load in (
            (axes[0], "front", vehicle.front_cornering_stiffness_npr,
             vehicle.static_front_axle_load_n),
            (axes[1], "rear", vehicle.rear_cornering_stiffness_npr,
             vehicle.static_rear_axle_load_n)):
        ax.plot(alpha, tyres.fiala_force(alpha, c, vehicle.friction_coefficient, load) / 1e3, "k--",
                lw=1.5, label=f"paper Fiala, C = {c / 1e3:.0f} kN/rad")
        for i, res in enumerate(results):
            sweep = res.rear_peak if axle == "rear" and res.rear_peak else res.lateral.get(
                speed_mps)
            if sweep is None:
                continue
            curve = getattr(sweep, axle)
            ax.plot(curve.slip_angle_rad, np.array(curve.lateral_force_n) / 1e3, ".", ms=2,
                    color=colours[i % len(colours)],
                    label=f"{res.label}: C = {curve.cornering_stiffness_npr / 1e3:.0f} kN/rad,"
                          f" peak at {curve.peak_slip_angle_rad:.3f} rad")
        ax.set_title(f"{axle} axle, {speed_mps:g} m/s ramp steer"
                     + (" (front grip x 1.3)" if axle == "rear" else ""))
        ax.set_xlabel("slip angle (rad)")
        ax.set_ylabel("lateral force (kN)")
        ax.set_xlim(0.0, 0.5)
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    ax = axes[2]
    ax.axvspan(0.03, 0.20, color="0.9", label="target: peak at 0.03-0.20")
    for i, res in enumerate(results):
        lc = res.longitudinal
        if lc is None or not lc.slip_ratio:
            continue
        k = np.maximum(np.array(lc.slip_ratio), 1e-5)
        ax.plot(k, lc.force_over_load, ".", ms=2, color=colours[i % len(colours)],
                label=f"{res.label}: peak at {lc.peak_slip_ratio:.3g}")
    ax.set_xscale("log")
    ax.set_xlim(1e-4, 1.0)
    ax.set_ylim(0.0, 1.15)
    ax.set_xlabel("|slip ratio| of the rear axle")
    ax.set_ylabel("|F_x| / F_z")
    ax.set_title("rear axle: throttle ramp (10 m/s), regen ramp (20 m/s)")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Tyre curves of the plants (quasi-steady, free car) against the paper's Fiala")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_plant_check(plants: list[str], overrides: list[str] | None = None,
                    out_dir: Path | None = None, progress: Progress = quiet,
                    speeds: tuple[float, ...] = STIFFNESS_SPEEDS_MPS) -> dict:
    """{"plants": {label: summary}}; with out_dir also plant_check.json and tyre_curves.png."""
    for p in plants:  # every plant checked before the first is measured
        check_plant(p, overrides)
    results = [characterise(p, overrides, speeds=speeds, progress=progress) for p in plants]
    report = {"plants": {r.label: r.summary for r in results}}
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(out_dir / "plant_check.json", report)
        plot_tyre_overlay(results, out_dir / "tyre_curves.png")
    return report
