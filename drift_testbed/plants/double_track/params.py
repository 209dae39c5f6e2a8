"""Settings of the double-track plant (`[plant] type = "double-track"`).

Every default is derived in docs/plants/double-track.md; the one-line reason sits
next to each field below.
"""

from __future__ import annotations

import dataclasses

from controller.validation import require_range
from drift_testbed.plants.common import SteerByWireParams


@dataclasses.dataclass(frozen=True)
class DoubleTrackPlantParams(SteerByWireParams):
    """SteerByWireParams (the steer-by-wire and drag fields) plus:

    | field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | integration step (semi-implicit Euler) |
    | cog_height_m | m | CoG height (longitudinal and lateral load transfer) |
    | track_width_m | m | track, both axles |
    | front_roll_stiffness_share | - | front axle's share of the lateral load transfer |
    | load_transfer_time_constant_s | s | lag of the accelerations behind the loads |
    | relaxation_length_m | m | lateral relaxation length sigma_alpha |
    | longitudinal_relaxation_length_m | m | longitudinal relaxation length sigma_kappa |
    | relaxation_min_speed_mps | m/s | relaxation rate uses max(abs(v_x), this) |
    | lateral_shape_factor | - | Magic Formula C_y |
    | lateral_curvature_factor | - | Magic Formula E_y |
    | longitudinal_slip_stiffness | 1/unit slip | K_x / F_z (B_x C_x D_x = this x F_z) |
    | longitudinal_shape_factor | - | Magic Formula C_x |
    | longitudinal_curvature_factor | - | Magic Formula E_x |
    | friction_load_sensitivity | - | mu falls by this fraction per unit of F_z / F_z0 - 1 |
    | rolling_resistance_coefficient | - | rolling-resistance torque f_r F_z r_w per wheel |
    | wheel_radius_m | m | rolling radius of every wheel |
    | wheel_inertia_kgm2 | kg m^2 | spin inertia of each wheel |
    | rotor_inertia_kgm2 | kg m^2 | motor rotor inertia (x gear^2 on the differential carrier) |
    | steering_limit_rad | rad | largest road-wheel angle command |

    The car itself is Table I (controller.vehicle defaults) and MotorParams, not the
    scenario's [vehicle] (that is the controller's model): the CommonPlantParams fields
    perturb it. mass_scale multiplies m and I_zz (not the wheel spin inertia),
    cog_shift_m moves the CoG forward (a -= shift, b += shift).
    """

    timestep_s: float = 0.001  # the paper's 1 kHz plant rate
    cog_height_m: float = 0.5  # docs/plants/mujoco.md: EV with floor battery, 0.45-0.55 m
    track_width_m: float = 1.6  # docs/plants/mujoco.md: class typical 1.58-1.60 m
    # 55/45: road cars carry more roll stiffness at the front (understeer at the limit);
    # the MuJoCo car's 45/50 kN/m springs have no anti-roll bars, this adds the usual one
    front_roll_stiffness_share: float = 0.55
    # ~ the centroid delay 2 zeta / omega_n of the MuJoCo car's 1.6 Hz, zeta 0.34 ride modes
    load_transfer_time_constant_s: float = 0.05
    # sigma_alpha ~ C_alpha / lateral carcass stiffness (66-79 kN/rad / ~150 kN/m)
    relaxation_length_m: float = 0.5
    # shorter than the lateral one (stiffer carcass fore-aft), Pacejka Ch. 7
    longitudinal_relaxation_length_m: float = 0.3
    # below 1 m/s the tyre acts as a damped spring instead of a lag that never relaxes
    relaxation_min_speed_mps: float = 1.0
    # C_y 1.4 with E_y -1.5: lateral peak at 0.143 / 0.115 rad (front / rear), 0.86-0.88
    # of the peak at 0.5 rad sideslip, 0.81 when fully sliding (derivation in the docs)
    lateral_shape_factor: float = 1.4
    lateral_curvature_factor: float = -1.5
    # K_x = 25 F_z (~1.5-1.8 x the per-load cornering stiffness): peak at kappa 0.116
    longitudinal_slip_stiffness: float = 25.0
    longitudinal_shape_factor: float = 1.65  # Pacejka's typical longitudinal C
    longitudinal_curvature_factor: float = 0.3  # 0.82 of the peak at kappa 0.5, 0.74 at 1
    # 10 % less mu per 100 % more load: degressive load dependence of road tyres
    friction_load_sensitivity: float = 0.1
    rolling_resistance_coefficient: float = 0.01  # passenger tyres on asphalt 0.01-0.015
    wheel_radius_m: float = 0.33  # MotorParams.wheel_radius_m, 235/45 R18
    wheel_inertia_kgm2: float = 1.2  # docs/plants/mujoco.md: 25 kg wheel + tyre, k 0.22 m
    rotor_inertia_kgm2: float = 0.03  # docs/plants/mujoco.md (2.43 kg m^2 at the carrier)
    steering_limit_rad: float = 0.6  # the MuJoCo car's steering servo range

    def __post_init__(self) -> None:
        super().__post_init__()
        # Bounds: wide enough for mismatch studies, narrow enough to stay a road car
        # and to keep the explicit 1 kHz integration inside its measured stable range.
        r = require_range
        r(self, "timestep_s", 0.0, 0.002, low_open=True, unit="s",
          why="semi-implicit Euler; measured stable and converged up to 2 ms")
        r(self, "cog_height_m", 0.2, 1.2, unit="m")
        r(self, "track_width_m", 1.0, 2.5, unit="m")
        r(self, "front_roll_stiffness_share", 0.2, 0.8)
        r(self, "load_transfer_time_constant_s", 0.0, 1.0, unit="s")
        r(self, "relaxation_length_m", 0.05, 2.0, unit="m")
        r(self, "longitudinal_relaxation_length_m", 0.05, 2.0, unit="m")
        r(self, "relaxation_min_speed_mps", 0.1, 5.0, unit="m/s")
        r(self, "lateral_shape_factor", 1.0, 1.9, why="MF: a peak needs C > 1, C < 2")
        r(self, "lateral_curvature_factor", -5.0, 1.0, high_open=True,
          why="MF: E < 1 keeps the force rising to its peak")
        r(self, "longitudinal_slip_stiffness", 5.0, 60.0, unit="1/unit slip")
        r(self, "longitudinal_shape_factor", 1.0, 1.9, why="MF: a peak needs C > 1, C < 2")
        r(self, "longitudinal_curvature_factor", -5.0, 1.0, high_open=True,
          why="MF: E < 1 keeps the force rising to its peak")
        r(self, "friction_load_sensitivity", 0.0, 0.25,
          why="mu stays > 0 at any load the car can put on one wheel")
        r(self, "rolling_resistance_coefficient", 0.0, 0.05)
        r(self, "wheel_radius_m", 0.2, 0.5, unit="m")
        r(self, "wheel_inertia_kgm2", 0.3, 5.0, unit="kg m^2")
        r(self, "rotor_inertia_kgm2", 0.0, 0.2, unit="kg m^2")
        r(self, "steering_limit_rad", 0.1, 1.0, unit="rad")
