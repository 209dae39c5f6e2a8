"""Named plant perturbations for robustness studies (model mismatch, parameter mismatch).

A perturbation changes the *plant* only: it maps a value to `[plant]` overrides
of a scenario, while the controller keeps the scenario's [vehicle] (its nominal
single-track model) and [nmpc] settings. On the MuJoCo plant a sweep therefore
measures model mismatch (multibody car, load transfer, combined-slip tyres)
plus the perturbation; on the single-track plant (same field names) it measures
the parameter mismatch alone.

This module is the catalogue of named perturbations; each registered plant
declares which of them it supports (`PlantSpec.perturbations`, see
`drift-testbed list --plants`), and its settings dataclass has the field each
one maps to (drift_testbed.plants.common.CommonPlantParams for the shared ones).

Every perturbation is usable in `drift-testbed sweep --vary NAME=...` (or the
dotted key it maps to, e.g. `--vary plant.friction_scale=...`). `--vary NAME`
without values in a Monte-Carlo sweep draws uniformly from the default range;
`--vary all` takes every perturbation the scenario's plant supports.

Meaning (the value maps to `plant.<field>=value` unless stated):
- friction: tyre-road mu of all four tyres x value (wet road < 1).
- front_friction, rear_friction: extra mu factor on one axle (worn or cold tyres).
- mass: every body mass and inertia x value, CoG unchanged (MuJoCo); m and I_zz x
  value (single-track).
- payload_kg: payload at the CoG, mapped to mass_scale = 1 + value / 1937 kg.
- yaw_inertia: whole-car I_zz x value, on top of mass.
- cog_shift_m: CoG moved forward (+) / rearward (-); axle loads and lever arms follow.
- cog_height_m: CoG height at rest, i.e. load transfer (the plants with a height:
  MuJoCo, double-track, CommonRoad). The controller's model transfers load to the rear
  axle when its own vehicle.cog_height_m > 0, so an oracle run tells it the height.
- motor_torque: the throttle -> motor torque map x value (weaker or stronger motor).
- steering_bandwidth_hz: corner frequency of the steering actuator, and
- steering_delay_s: pure delay of the steering command (the plants with a steer-by-wire
  actuator: MuJoCo, double-track, CommonRoad).
- noise_speed_mps, noise_sideslip_rad, noise_yaw_rate_radps: std of white noise on
  the V, beta, r the controller measures.
- latency_s: age of the V, beta, r samples the controller gets.

Model counterparts (`sweep --oracle`): a perturbation the controller's single-track
model can represent has a `model` map from the value to [vehicle] fields (friction,
mass, payload, yaw inertia, CoG shift, CoG height where the model transfers load, motor
torque). An oracle run is the same draw with those fields told the truth, so a failure
whose oracle passes is model mismatch, one whose oracle fails is structural (what the
model cannot represent: per-axle friction, noise, latency, the steering actuator, the
plant's own tyres) or infeasible. Per-axle friction has none: the model has one mu.

The default ranges are "plausible for one car on one day": +/-15 % on
quantities that are usually identified to within a few percent, a payload of
up to three passengers, dry to damp asphalt, sensor noise of an automotive
GNSS/IMU fusion (0.1 m/s, 0.6 deg, 0.6 deg/s) and up to two controller samples
of latency or steering delay. Noise realisations come from the run's seed
(scenario `seed`, which the sweep sets per run), so every run is reproducible.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from controller.errors import ConfigError
from controller.validation import short_repr

PAYLOAD_REFERENCE_MASS_KG = 1937.0  # the rwd_car (and Table I) kerb mass


@dataclasses.dataclass(frozen=True)
class Perturbation:
    name: str
    key: str  # field of the plant params, i.e. the override `plant.<key>=...`
    unit: str
    nominal: float
    default_range: tuple[float, float]
    meaning: str
    # value -> the plant field's value (identity for all but payload_kg)
    scale: float = 1.0
    offset: float = 0.0
    # (plant field's value, get) -> the [vehicle] fields that tell the model the truth,
    # dotted below vehicle (e.g. "motor.peak_torque_nm"); get(field) is the model's value
    # of a field so far. None: the model has no counterpart
    model: Callable[[float, Callable[[str], float]], dict[str, float]] | None = None

    def plant_value(self, value: float) -> float:
        return self.offset + self.scale * value

    def overrides(self, value) -> list[str]:
        return [f"plant.{self.key}={self.plant_value(float(value))!r}"]

def _scaled(*fields: str):
    def fields_of(value, get):
        return {f: get(f) * value for f in fields}
    return fields_of


def _cog_shift(shift, get):
    # forward (+) shortens the front lever arm, as the plants move the CoG
    return {"cog_to_front_axle_m": get("cog_to_front_axle_m") - shift,
            "cog_to_rear_axle_m": get("cog_to_rear_axle_m") + shift}


def _cog_height(height, get):
    # only a model that transfers load (cog_height_m > 0) has a height to tell
    return {"cog_height_m": height} if get("cog_height_m") > 0 else {}


PERTURBATIONS: dict[str, Perturbation] = {p.name: p for p in [
    Perturbation("friction", "friction_scale", "-", 1.0, (0.7, 1.1),
                 "tyre-road mu of all tyres x value", model=_scaled("friction_coefficient")),
    Perturbation("front_friction", "front_friction_scale", "-", 1.0, (0.85, 1.15),
                 "extra mu factor on the front axle"),
    Perturbation("rear_friction", "rear_friction_scale", "-", 1.0, (0.85, 1.15),
                 "extra mu factor on the rear axle"),
    Perturbation("mass", "mass_scale", "-", 1.0, (0.9, 1.2),
                 "every body mass and inertia x value, CoG unchanged",
                 model=_scaled("mass_kg", "yaw_inertia_kgm2")),
    Perturbation("payload_kg", "mass_scale", "kg", 0.0, (0.0, 250.0),
                 "payload at the CoG: mass_scale = 1 + value / 1937 kg",
                 scale=1.0 / PAYLOAD_REFERENCE_MASS_KG, offset=1.0,
                 model=_scaled("mass_kg", "yaw_inertia_kgm2")),
    Perturbation("yaw_inertia", "yaw_inertia_scale", "-", 1.0, (0.85, 1.15),
                 "whole-car yaw inertia x value", model=_scaled("yaw_inertia_kgm2")),
    Perturbation("cog_shift_m", "cog_shift_m", "m", 0.0, (-0.1, 0.1),
                 "CoG moved forward (+) / rearward (-)", model=_cog_shift),
    Perturbation("cog_height_m", "cog_height_m", "m", 0.5, (0.45, 0.6),
                 "CoG height at rest", model=_cog_height),
    Perturbation("motor_torque", "motor_torque_scale", "-", 1.0, (0.8, 1.1),
                 "throttle -> motor torque map x value",
                 model=_scaled("motor.peak_torque_nm", "motor.peak_power_w")),
    Perturbation("steering_bandwidth_hz", "steering_bandwidth_hz", "Hz", 10.0, (4.0, 15.0),
                 "corner frequency of the steering actuator"),
    Perturbation("steering_delay_s", "steering_delay_s", "s", 0.0, (0.0, 0.03),
                 "pure delay of the steering command"),
    Perturbation("noise_speed_mps", "noise_speed_mps", "m/s", 0.0, (0.0, 0.1),
                 "std of white noise on measured V"),
    Perturbation("noise_sideslip_rad", "noise_sideslip_rad", "rad", 0.0, (0.0, 0.01),
                 "std of white noise on measured beta"),
    Perturbation("noise_yaw_rate_radps", "noise_yaw_rate_radps", "rad/s", 0.0, (0.0, 0.01),
                 "std of white noise on measured r"),
    Perturbation("latency_s", "latency_s", "s", 0.0, (0.0, 0.02),
                 "age of the measurements the controller gets"),
]}


# The perturbations that map to drift_testbed.plants.common.CommonPlantParams fields:
# any plant whose settings subclass it can declare these.
COMMON = ("friction", "front_friction", "rear_friction", "mass", "payload_kg", "yaw_inertia",
          "cog_shift_m", "motor_torque", "noise_speed_mps", "noise_sideslip_rad",
          "noise_yaw_rate_radps", "latency_s")


def get(name: str) -> Perturbation:
    try:
        return PERTURBATIONS[name]
    except KeyError:
        raise ConfigError(f"unknown perturbation {short_repr(name)} (known: "
                          f"{', '.join(PERTURBATIONS)}; or a dotted key like "
                          "plant.friction_scale)") from None


def resolve(entries) -> dict[str, Perturbation]:
    """A plant's declared perturbations (catalogue names or its own Perturbation objects)."""
    out = {}
    for entry in entries:
        p = entry if isinstance(entry, Perturbation) else get(entry)
        out[p.name] = p
    return out


def for_plant(spec) -> list[Perturbation]:
    """Every perturbation a plant (a PlantSpec) supports, payload_kg left out (it
    duplicates mass)."""
    return [p for p in spec.supported_perturbations().values() if p.name != "payload_kg"]


def overrides_for(name_or_key: str, value, spec) -> list[str]:
    """Scenario overrides for one varied quantity: a perturbation name or a dotted key."""
    if "." in name_or_key:
        text = value if isinstance(value, str) else repr(value)
        return [f"{name_or_key}={text}"]
    supported = spec.supported_perturbations()
    if name_or_key not in supported:
        get(name_or_key)  # an unknown name is reported with the catalogue
        raise ConfigError(f"perturbation {name_or_key!r} is not supported by plant "
                          f"{spec.name!r} (it supports: {', '.join(supported)})")
    return supported[name_or_key].overrides(value)


def oracle_overrides(params: dict, spec, vehicle) -> list[str]:
    """[vehicle] overrides that tell the controller's model the truth about a draw's
    perturbations (params: name -> value, in --vary order; spec: the PlantSpec; vehicle:
    the scenario's VehicleParams). Applied in order on the model as it changes, so that
    yaw_inertia scales the inertia that mass already scaled, as the plants do. On a plant
    whose car is the model (capabilities.car_from_vehicle) the told perturbations are
    also set back to nominal on the plant, which then stays the same car. Empty: none of
    the perturbations has a model counterpart."""
    supported = spec.supported_perturbations()
    told: dict[str, float] = {}

    def get(dotted: str) -> float:
        if dotted in told:
            return told[dotted]
        node = vehicle
        for part in dotted.split("."):
            node = getattr(node, part)
        return float(node)

    by_key = {p.key: p for p in supported.values() if p.scale == 1.0 and p.offset == 0.0}
    untold: list[str] = []
    for name, value in params.items():
        # a dotted plant key (--vary plant.friction_scale=...) is its perturbation's field
        p = (by_key.get(name.removeprefix("plant.")) if name.startswith("plant.")
             else supported.get(name))
        if p is not None and p.model is not None and isinstance(value, int | float):
            fields = p.model(p.plant_value(float(value)), get)
            told.update(fields)
            if fields and spec.capabilities.car_from_vehicle:
                # the plant's car is the model's x the perturbation: told, the model
                # carries it, so the plant's factor goes back to its nominal value
                untold += p.overrides(p.nominal)
    return [f"vehicle.{k}={v!r}" for k, v in told.items()] + untold
