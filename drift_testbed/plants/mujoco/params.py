"""Settings of the MuJoCo plant: compile-time model variants plus wrapper-level effects."""

from __future__ import annotations

import dataclasses

from controller.validation import require, short_repr
from drift_testbed.plants.common import SteerByWireParams

#: tyre variants of a MuJoCo car: the calibrated contact tyre and the one before it
TYRES = ("calibrated", "legacy")


@dataclasses.dataclass(frozen=True)
class MujocoPlantParams(SteerByWireParams):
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
      "legacy" (the tyre before the calibrated one: stiffness proportional to speed,
      chattering sliding contacts), see docs/plants/mujoco.md "Tyres" |

    Compile-time (applied with MjSpec, see drift_testbed.plants.mujoco.variants):

    | field | unit | meaning |
    | --- | --- | --- |
    | cog_height_m | m | whole-vehicle CoG height at static ride height (None = model's) |
    | steering_bandwidth_hz | Hz | corner frequency of the steering-actuator filter |
      (SteerByWireParams) |
    | tyre_slip_decay_per_s | 1/s | legacy tyre only: constant rate b at which contact friction
      drives slip velocity to 0 (pair solreffriction damping; None = 30 /s) |

    Wrapper-level (drift_testbed.plants.mujoco.plant): the other SteerByWireParams fields,
    steering_rate_limit_radps, steering_delay_s, drag_area_m2, air_density_kgpm3.
    """

    model: str = "rwd_car"
    tyre: str = "calibrated"
    cog_height_m: float | None = None
    tyre_slip_decay_per_s: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        from drift_testbed.plants.mujoco.variants import check_model_name

        check_model_name(self.model)
        require(self.tyre in TYRES, self, "tyre",
                f"expected one of {', '.join(map(repr, TYRES))}, got {short_repr(self.tyre)}")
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
