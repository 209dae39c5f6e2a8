"""Settings of the MuJoCo plant: compile-time model variants plus wrapper-level effects."""

from __future__ import annotations

import dataclasses

from controller.validation import require, require_range, short_repr
from drift_testbed.plants.common import CommonPlantParams

#: tyre variants of a MuJoCo car: the calibrated contact tyre and the one before issue 10
TYRES = ("calibrated", "legacy")


@dataclasses.dataclass(frozen=True)
class MujocoPlantParams(CommonPlantParams):
    """Settings of a MuJoCo plant (defaults = the nominal car of models/mjcf/<model>).

    The CommonPlantParams fields act as follows: friction_scale and the axle factors
    multiply every tyre's mu (nominal 1.0); mass_scale multiplies every body mass
    and inertia (CoG unchanged); yaw_inertia_scale is a whole-vehicle I_zz factor
    (the chassis absorbs it); cog_shift_m moves the whole-vehicle CoG;
    motor_torque_scale multiplies the MotorParams throttle -> torque map; the
    sensor fields act on measure().

    | field | unit | meaning |
    | --- | --- | --- |
    | model | - | name of a built-in MJCF car (a folder of models/mjcf with a scene.xml) |
    | tyre | - | "calibrated" (default: Table I cornering stiffness at every speed, no chatter) or
      "legacy" (the tyre before issue 10: stiffness proportional to speed, chattering
      sliding contacts), see docs/plants/mujoco.md "Tyres" |

    Compile-time (applied with MjSpec, see drift_testbed.plants.mujoco.variants):

    | field | unit | meaning |
    | --- | --- | --- |
    | cog_height_m | m | whole-vehicle CoG height at static ride height (None = model's) |
    | steering_bandwidth_hz | Hz | corner frequency of the steering-actuator filter |
    | tyre_slip_decay_per_s | 1/s | legacy tyre only: constant rate b at which contact friction
      drives slip velocity to 0 (pair solreffriction damping; None = 30 /s) |

    Wrapper-level (drift_testbed.plants.mujoco.plant):

    | field | unit | meaning |
    | --- | --- | --- |
    | steering_rate_limit_radps | rad/s | road-wheel angle rate limit of the steer-by-wire |
    | steering_delay_s | s | pure delay of the steering command (0 = none) |
    | drag_area_m2 | m^2 | aerodynamic C_d A at the CoG (0 = no drag) |
    | air_density_kgpm3 | kg/m^3 | for the drag force |
    """

    model: str = "rwd_car"
    tyre: str = "calibrated"
    cog_height_m: float | None = None
    steering_bandwidth_hz: float = 10.0
    tyre_slip_decay_per_s: float | None = None
    # 2 rad/s road wheel (~2400 deg/s at the steering wheel) is a fast steer-by-wire
    # rack, like Stanford MARTY's; it only binds if the controller asks for more.
    steering_rate_limit_radps: float = 2.0
    steering_delay_s: float = 0.0
    drag_area_m2: float = 0.5
    air_density_kgpm3: float = 1.2

    def __post_init__(self) -> None:
        super().__post_init__()
        from drift_testbed.plants.mujoco.variants import check_model_name

        check_model_name(self.model)
        require(self.tyre in TYRES, self, "tyre",
                f"expected one of {', '.join(map(repr, TYRES))}, got {short_repr(self.tyre)}")
        for name in ("steering_bandwidth_hz", "steering_rate_limit_radps", "air_density_kgpm3"):
            require(getattr(self, name) > 0, self, name, "must be > 0")
        if self.cog_height_m is not None:
            require(
                isinstance(self.cog_height_m, int | float)
                and not isinstance(self.cog_height_m, bool),
                self,
                "cog_height_m",
                f"expected a number or None, got {self.cog_height_m!r}",
            )
            object.__setattr__(self, "cog_height_m", float(self.cog_height_m))
            require(
                0.2 <= self.cog_height_m <= 1.2, self, "cog_height_m", "must be in [0.2, 1.2] m"
            )
        if self.tyre_slip_decay_per_s is not None:
            value = self.tyre_slip_decay_per_s
            number = isinstance(value, int | float) and not isinstance(value, bool)
            message = f"expected a number or None, got {value!r}"
            require(number, self, "tyre_slip_decay_per_s", message)
            object.__setattr__(self, "tyre_slip_decay_per_s", float(value))
            ok = 0.0 < value <= 1000.0
            require(ok, self, "tyre_slip_decay_per_s", "must be in (0, 1000] 1/s")
            # the calibrated tyre schedules b itself (b = K / V); a constant b is the old tyre
            require(self.tyre == "legacy", self, "tyre_slip_decay_per_s",
                    "only applies to tyre = 'legacy' (the calibrated tyre schedules the "
                    "friction damping with speed)")
        require(
            self.steering_bandwidth_hz <= 100.0,
            self,
            "steering_bandwidth_hz",
            "must be <= 100 Hz (the filter is integrated at 1 kHz)",
        )
        for name in ("steering_delay_s", "drag_area_m2"):
            require(getattr(self, name) >= 0, self, name, "must be >= 0")
        require(self.steering_delay_s <= 1.0, self, "steering_delay_s", "must be <= 1 s")
        # beyond these the numbers describe no road car (a rack at 100 rad/s is a step)
        require_range(self, "steering_rate_limit_radps", 0.0, 100.0, low_open=True,
                      unit="rad/s")
        require_range(self, "drag_area_m2", 0.0, 20.0, unit="m^2")
        require_range(self, "air_density_kgpm3", 0.0, 10.0, low_open=True, unit="kg/m^3")
