"""Vehicle and motor parameters (paper Table I) and the throttle-to-force map.

The paper does not give the throttle -> rear-force map. We model one electric
motor driving the rear axle through a fixed gear and an open differential:

    T_avail(w) = min(T_peak, P_peak / |w|)           (torque / power limit)
    T_avail = 0 above the motor's maximum speed
    T_motor = tau / 100 * T_avail                      (tau in %, tau < 0 regenerates)
    F_xr    = T_motor * gear / wheel_radius           (total rear-axle force)

The MuJoCo plant applies T_motor with w the measured motor speed; the
single-track model, which has no wheel speeds, uses the free-rolling estimate
w = V * gear / wheel_radius. Values are those of a mid-size RWD electric
sedan (peak 400 N m, 250 kW, gear 9.0, r_w = 0.33 m): full throttle asks for
10.9 kN at the rear axle, more than mu * F_z,r = 9.3 kN, so flooring the pedal
in a corner saturates the rear tyres (power oversteer, the premise of the paper).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca

from controller.validation import check_fields, require, require_range

GRAVITY_MPS2 = 9.81


@dataclasses.dataclass(frozen=True)
class MotorParams:
    """Electric motor + single-speed gear, shared by the NMPC model and the MuJoCo plant.

    | field | unit | meaning |
    | --- | --- | --- |
    | peak_torque_nm | N m | motor torque limit (both directions) |
    | peak_power_w | W | motor power limit |
    | max_speed_radps | rad/s | motor speed above which no torque is produced |
    | gear_ratio | - | motor speed / wheel speed |
    | wheel_radius_m | m | rolling radius of the rear wheels |
    """

    peak_torque_nm: float = 400.0
    peak_power_w: float = 250e3
    max_speed_radps: float = 1675.0  # 16 000 rpm
    gear_ratio: float = 9.0
    wheel_radius_m: float = 0.33

    def __post_init__(self) -> None:
        check_fields(self)
        # generous bounds (a go-kart to a truck): beyond them the numbers are not a car
        require_range(self, "peak_torque_nm", 0.0, 1e5, low_open=True, unit="N m")
        require_range(self, "peak_power_w", 0.0, 1e7, low_open=True, unit="W")
        require_range(self, "max_speed_radps", 0.0, 1e5, low_open=True, unit="rad/s")
        require_range(self, "gear_ratio", 0.0, 100.0, low_open=True)
        require_range(self, "wheel_radius_m", 0.05, 2.0, unit="m",
                      why="a wheel of 5 cm is a toy's; the wheel force divides by it")

    def motor_torque_nm(self, throttle_pct, motor_speed_radps):
        """Motor torque for a throttle in % (works on floats and CasADi symbols)."""
        w = ca.fabs(motor_speed_radps)
        # fmax keeps the power limit finite at standstill
        available = ca.fmin(self.peak_torque_nm, self.peak_power_w / ca.fmax(w, 1e-3))
        available = ca.if_else(w > self.max_speed_radps, 0.0, available)
        return throttle_pct / 100.0 * available

    def rear_force_n(self, throttle_pct, speed_mps):
        """Rear-axle force of the single-track model (free-rolling motor-speed estimate)."""
        w = speed_mps * self.gear_ratio / self.wheel_radius_m
        return self.motor_torque_nm(throttle_pct, w) * self.gear_ratio / self.wheel_radius_m

    def throttle_for_force(self, force_n: float, speed_mps: float) -> float:
        """Inverse of rear_force_n at a given speed (throttle in %, may exceed +/-100)."""
        unit = float(self.rear_force_n(100.0, speed_mps))
        if unit == 0.0:
            return math.copysign(math.inf, force_n) if force_n else 0.0
        return 100.0 * force_n / unit


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Single-track vehicle parameters, defaults from the paper's Table I.

    | field | unit | meaning |
    | --- | --- | --- |
    | mass_kg | kg | whole-vehicle mass m |
    | yaw_inertia_kgm2 | kg m^2 | yaw moment of inertia I_zz |
    | cog_to_front_axle_m | m | a |
    | cog_to_rear_axle_m | m | b |
    | front_cornering_stiffness_npr | N/rad | axle cornering stiffness C_af |
    | rear_cornering_stiffness_npr | N/rad | axle cornering stiffness C_ar |
    | friction_coefficient | - | tyre-road mu |
    | steering_ratio | - | kappa_delta, road-wheel angle / steering-wheel angle |
    | gravity_mps2 | m/s^2 | g |
    | sliding_friction_ratio | - | F_y far beyond the peak / F_y,max (1: eq. (2), no fall) |
    | sliding_slip_width | - | tan(alpha) beyond the peak over which F_y falls |
    | cog_height_m | m | CoG height h: the rear axle's load transfer (0: static loads, eq. 3) |
    """

    mass_kg: float = 1937.0
    yaw_inertia_kgm2: float = 1287.0
    cog_to_front_axle_m: float = 1.347
    cog_to_rear_axle_m: float = 1.393
    front_cornering_stiffness_npr: float = 132e3
    rear_cornering_stiffness_npr: float = 158e3
    friction_coefficient: float = 1.0
    steering_ratio: float = 0.048
    gravity_mps2: float = GRAVITY_MPS2
    # Not in the paper (its eq. (2) stays flat at F_y,max beyond the peak; 1.0 gives it
    # back, as the paper's controller does). A real tyre slides with less force than its
    # peak: 0.85 and 0.2 are the least-squares fit over alpha = 0.1-0.8 rad to a Magic
    # Formula curve with the same stiffness and peak and textbook dry-asphalt shape factors
    # C = 1.4, E = -1.5 (0.88 of the peak at 0.4 rad, 0.85 at 0.8; fit RMS 2 % of the peak).
    # Why it matters: with a flat rear the model cannot predict that a rear sliding past
    # its peak lets go, so the plans catch late; with it the CommonRoad car no longer spins,
    # the double-track paper-drift hold is 0.004 rad instead of 0.010 and MuJoCo's 0.012
    # instead of 0.018 (docs/results/additions.md).
    sliding_friction_ratio: float = 0.85
    sliding_slip_width: float = 0.2
    # Not in the paper (its model has static axle loads; 0.0 gives them back). The rear
    # axle's load grows by h / L of the body-x force (controller.model.rear_axle_load_n).
    # 0.5 m is the car's CoG height (an EV with a floor battery; the plants' cars have
    # 0.5 m, docs/plants/); it is a property of the car, not a tuning knob: on the
    # CommonRoad car h = 0.3 / 0.5 / 0.7 in the model give a paper-drift hold of 0.054 /
    # 0.046 / 0.057 rad, the best at the car's own value (docs/design-choices.md).
    cog_height_m: float = 0.5
    motor: MotorParams = dataclasses.field(default_factory=MotorParams)

    def __post_init__(self) -> None:
        check_fields(self)
        # generous bounds (a go-kart to a truck): beyond them the numbers are not a car
        require_range(self, "mass_kg", 50.0, 5e4, unit="kg")
        require_range(self, "yaw_inertia_kgm2", 1.0, 1e6, unit="kg m^2")
        # lower bounds where a field divides (the axle loads by the wheelbase shares, the
        # tyre's saturation by mu g): tiny positive values gave a division by zero
        for name in ("cog_to_front_axle_m", "cog_to_rear_axle_m"):
            require_range(self, name, 0.1, 10.0, unit="m",
                          why="a car's axles are at least 0.1 m from its centre of gravity")
        for name in ("front_cornering_stiffness_npr", "rear_cornering_stiffness_npr"):
            require_range(self, name, 0.0, 1e7, low_open=True, unit="N/rad")
        # 1e-3, not a road's 0.05 (wet ice): the plants build their axles' VehicleParams
        # with mu x their friction scales (>= 0.05 each, drift_testbed.plants.common)
        require_range(self, "friction_coefficient", 1e-3, 3.0,
                      why="no road is this slippery; the tyre's peak force mu F_z divides")
        require_range(self, "steering_ratio", 0.005, 1.0,
                      why="road-wheel over steering-wheel angle, at least 1:200; the wheel "
                          "angle is the road-wheel angle divided by it")
        require_range(self, "gravity_mps2", 1.0, 100.0, unit="m/s^2",
                      why="the Moon has 1.6; the axle loads are m g")
        require_range(self, "sliding_friction_ratio", 0.3, 1.0,
                      why="a tyre slides with a good part of its peak force")
        require_range(self, "sliding_slip_width", 1e-3, 10.0,
                      why="the force's fall is divided by it: narrower is a step the NMPC's "
                          "linearisation cannot use")
        require_range(self, "cog_height_m", 0.0, 3.0, unit="m",
                      why="a car's CoG height above the road")
        require(isinstance(self.motor, MotorParams), self, "motor", "must be MotorParams")

    @property
    def wheelbase_m(self) -> float:
        return self.cog_to_front_axle_m + self.cog_to_rear_axle_m

    @property
    def static_front_axle_load_n(self) -> float:
        return self.mass_kg * self.gravity_mps2 * self.cog_to_rear_axle_m / self.wheelbase_m

    @property
    def static_rear_axle_load_n(self) -> float:
        return self.mass_kg * self.gravity_mps2 * self.cog_to_front_axle_m / self.wheelbase_m
