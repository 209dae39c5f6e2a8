"""Settings every built-in plant shares (the named perturbations of a robustness study)
and the helpers a plant uses to implement them.

A plant's own settings dataclass subclasses CommonPlantParams, so a perturbation
(drift_testbed.plants.perturbations) means the same on every plant that declares
it, with the same names, units and bounds, and `drift-testbed run SCENARIO
--plant NAME` can carry these fields over from one plant to another. Subclassing
gives a class every field; the plant declares which of them it models (its
PlantSpec's perturbations and its capabilities.friction_step), and the others are
refused (drift_testbed.plants.registry.PlantSpec.modelled_fields).

Helpers (exported from drift_testbed.plants): FrictionStep and after_friction_step
for the friction step, finite_command for apply(); the sensor is in sensors.py.
"""

from __future__ import annotations

import dataclasses
import math

from controller.errors import StateError
from controller.validation import check_fields, require, require_range, short_repr

# the least friction scale: a tyre of mu 1 on wet ice
MIN_FRICTION_SCALE = 0.05


@dataclasses.dataclass(frozen=True)
class CommonPlantParams:
    """| field | unit | meaning |
    | --- | --- | --- |
    | friction_scale | - | multiplies the tyre-road mu of every tyre |
    | front_friction_scale, rear_friction_scale | - | extra mu factor per axle |
    | mass_scale | - | multiplies the vehicle mass and its inertia (CoG unchanged) |
    | yaw_inertia_scale | - | extra yaw-inertia factor on top of mass_scale |
    | cog_shift_m | m | CoG moved forward (+) / rearward (-) |
    | motor_torque_scale | - | multiplies the throttle -> motor torque map (peak torque and power) |
    | noise_speed_mps, noise_sideslip_rad | m/s, rad | std of white noise on measured V, beta |
    | noise_yaw_rate_radps | rad/s | std of white noise on measured r |
    | latency_s | s | age of the samples measure() returns |
    | friction_step_time_s | s | from then on every tyre's mu x friction_step_scale (None: never) |
    | friction_step_scale | - | the factor of that step (a wet patch: < 1) |

    The friction step happens at the first plant step call at or after its time (the
    loop steps the plant once per controller sample).
    """

    friction_scale: float = 1.0
    front_friction_scale: float = 1.0
    rear_friction_scale: float = 1.0
    mass_scale: float = 1.0
    yaw_inertia_scale: float = 1.0
    cog_shift_m: float = 0.0
    motor_torque_scale: float = 1.0
    noise_speed_mps: float = 0.0
    noise_sideslip_rad: float = 0.0
    noise_yaw_rate_radps: float = 0.0
    latency_s: float = 0.0
    friction_step_time_s: float | None = None
    friction_step_scale: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self)
        # Bounds wide enough for any robustness study, narrow enough that the
        # plants stay physical (a negative or zero mu, mass or motor is no car).
        # a lower bound: the tyres' peak forces divide by mu F_z (a tiny positive scale
        # divided by zero)
        for name in ("friction_scale", "front_friction_scale", "rear_friction_scale"):
            require_range(self, name, MIN_FRICTION_SCALE, 3.0,
                          why="wet ice on a tyre of mu 1; the tyre models divide by it")
        require(0.2 <= self.mass_scale <= 5.0, self, "mass_scale", "must be in [0.2, 5]")
        require(0.2 <= self.yaw_inertia_scale <= 5.0, self, "yaw_inertia_scale",
                "must be in [0.2, 5]")
        require(abs(self.cog_shift_m) <= 0.5, self, "cog_shift_m", "must be within +/- 0.5 m")
        require(0 < self.motor_torque_scale <= 3.0, self, "motor_torque_scale",
                "must be in (0, 3]")
        for name in ("noise_speed_mps", "noise_sideslip_rad", "noise_yaw_rate_radps"):
            require(0 <= getattr(self, name) <= 10.0, self, name, "must be in [0, 10]")
        require(0 <= self.latency_s <= 1.0, self, "latency_s", "must be in [0, 1] s")
        step = self.friction_step_time_s
        if step is not None:
            require(isinstance(step, int | float) and not isinstance(step, bool)
                    and math.isfinite(step), self, "friction_step_time_s",
                    f"expected a finite number or None, got {short_repr(step)}")
            object.__setattr__(self, "friction_step_time_s", float(step))
            require_range(self, "friction_step_time_s", 0.0, 3600.0, unit="s")
        require_range(self, "friction_step_scale", 0.0, 3.0, low_open=True)
        require(step is not None or self.friction_step_scale == 1.0, self,
                "friction_step_scale", "needs friction_step_time_s (when the step happens)")
        require(self.friction_scale * self.friction_step_scale >= MIN_FRICTION_SCALE, self,
                "friction_step_scale", f"friction_scale x friction_step_scale must be >= "
                f"{MIN_FRICTION_SCALE} (the friction after the step; wet ice)")


@dataclasses.dataclass(frozen=True)
class SteerByWireParams(CommonPlantParams):
    """CommonPlantParams plus the steer-by-wire actuator and the aerodynamic drag of the
    plants that model them (MuJoCo, double-track, CommonRoad), declared once with one
    bound each:

    | field | unit | meaning |
    | --- | --- | --- |
    | steering_bandwidth_hz | Hz | corner frequency of the first-order steering actuator |
    | steering_rate_limit_radps | rad/s | road-wheel angle rate limit of the steer-by-wire |
    | steering_delay_s | s | pure delay of the steering command (0 = none) |
    | drag_area_m2 | m^2 | aerodynamic C_d A at the CoG (0 = no drag) |
    | air_density_kgpm3 | kg/m^3 | for the drag force |

    Defaults: the MuJoCo car's (10 Hz steering filter; 2 rad/s road wheel, ~2400 deg/s at
    the steering wheel, a fast steer-by-wire rack like Stanford MARTY's, which binds only
    if the controller asks for more; C_d A 0.5 m^2 of a mid-size EV sedan).
    """

    steering_bandwidth_hz: float = 10.0
    steering_rate_limit_radps: float = 2.0
    steering_delay_s: float = 0.0
    drag_area_m2: float = 0.5
    air_density_kgpm3: float = 1.2

    def __post_init__(self) -> None:
        super().__post_init__()
        # 0.5 Hz (a 0.3 s time constant) is slower than any power-steering rack, and the
        # plants integrate the filter at 1 kHz, exact to 100 Hz
        require_range(self, "steering_bandwidth_hz", 0.5, 100.0, unit="Hz",
                      why="0.5 Hz is slower than any steering rack; integrated at 1 kHz")
        # beyond these the numbers describe no road car (a rack at 100 rad/s is a step)
        require_range(self, "steering_rate_limit_radps", 0.0, 100.0, low_open=True,
                      unit="rad/s")
        require_range(self, "steering_delay_s", 0.0, 1.0, unit="s")
        require_range(self, "drag_area_m2", 0.0, 20.0, unit="m^2")
        require_range(self, "air_density_kgpm3", 0.0, 10.0, low_open=True, unit="kg/m^3")


#: the two fields of the friction step (capability PlantCapabilities.friction_step)
FRICTION_STEP_FIELDS = ("friction_step_time_s", "friction_step_scale")


def common_fields() -> list[str]:
    """The names of the CommonPlantParams fields, in their order."""
    return [f.name for f in dataclasses.fields(CommonPlantParams)]


def after_friction_step(params):
    """The params the plant runs on after its friction step.

    params: a CommonPlantParams (or subclass). Returns a copy with friction_scale
    multiplied by friction_step_scale (capped at 3, the field's bound; every tyre, the
    axle factors unchanged) and no step left (friction_step_time_s None, scale 1). A
    plant that builds its model from params builds a second one from this at
    construction and switches to it when FrictionStep.due() says so."""
    return dataclasses.replace(params, friction_scale=min(
        3.0, params.friction_scale * params.friction_step_scale),
        friction_step_time_s=None, friction_step_scale=1.0)


class FrictionStep:
    """When a plant's friction step is due (CommonPlantParams.friction_step_*).

    Use: build it from the params in __init__, call reset() in the plant's reset() (the
    road is restored: the step happens again in the next run) and, at the start of
    step(), `if self._friction_step.due(self.time_s):` switch to the stepped road
    (mu x params.friction_step_scale on every tyre, e.g. through after_friction_step).
    The loop steps the plant once per controller sample, so the step takes effect at
    the first sample at or after friction_step_time_s. `done` is True when no step is
    left (also when the params have none)."""

    def __init__(self, params):
        self.time_s = params.friction_step_time_s
        self.done = self.time_s is None

    def reset(self) -> None:
        """Arm the step again (the plant's reset restores the original road)."""
        self.done = self.time_s is None

    def due(self, time_s: float) -> bool:
        """True once, at the first call at or after the step time (1 ns tolerance for
        times summed from plant steps); False before, after and without a step."""
        if self.done or time_s < self.time_s - 1e-9:
            return False
        self.done = True
        return True


def finite_command(plant: str, road_wheel_angle_rad, throttle_pct) -> tuple[float, float]:
    """(delta, tau) as floats, for Plant.apply().

    plant: the name used in the error. A NaN or infinite command raises StateError
    (controller.errors, exported as drift_testbed.plants.StateError) in apply(), where
    it came in, instead of surfacing as a non-finite state a step later; the loop then
    ends the run as plant_stopped. The plant contract checks this."""
    delta, tau = float(road_wheel_angle_rad), float(throttle_pct)
    if not (math.isfinite(delta) and math.isfinite(tau)):
        raise StateError(f"{plant}.apply: non-finite command delta={delta}, throttle={tau}")
    return delta, tau
