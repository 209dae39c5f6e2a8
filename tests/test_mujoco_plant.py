"""The MuJoCo plant: model properties, wrapper behaviour, open-loop characterisation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from controller.errors import ConfigError, StateError
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed.characterise import manoeuvres
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco import characterise as ch
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.plant import MujocoPlant
from drift_testbed.plants.mujoco.variants import available_models, build_model, mass_properties

TABLE_I = VehicleParams()
G = TABLE_I.gravity_mps2


@pytest.fixture(scope="module")
def plant() -> MujocoPlant:
    return MujocoPlant()


@pytest.fixture(scope="module")
def info(plant) -> dict:
    return ch.model_info(plant)


# --- model ------------------------------------------------------------------------
@pytest.mark.parametrize("name", available_models())
def test_every_scene_steps_10_s_of_random_controls_without_warnings(name):
    p = MujocoPlant(MujocoPlantParams(model=name))
    p.reset(PlanarState(speed_mps=10.0))
    rng = np.random.default_rng(0)
    for _ in range(1000):  # 100 Hz commands, 10 plant steps each
        p.apply(rng.uniform(-0.45, 0.45), rng.uniform(-100.0, 100.0))
        p.step(10)  # raises StateError on any MuJoCo warning or non-finite state
    assert p.time_s == pytest.approx(10.0)
    assert np.isfinite(p.measure()).all()


def test_mass_inertia_and_cog_match_table_i(info):
    assert info["mass_kg"] == pytest.approx(TABLE_I.mass_kg, rel=1e-9)
    assert info["yaw_inertia_kgm2"] == pytest.approx(TABLE_I.yaw_inertia_kgm2, rel=1e-3)
    assert info["cog_to_front_axle_m"] == pytest.approx(TABLE_I.cog_to_front_axle_m, abs=1e-3)
    assert info["cog_to_rear_axle_m"] == pytest.approx(TABLE_I.cog_to_rear_axle_m, abs=1e-3)
    assert info["wheel_radius_m"] == pytest.approx(MotorParams().wheel_radius_m)


def test_static_axle_loads_within_1_percent(info):
    assert info["static_front_axle_load_n"] == pytest.approx(
        TABLE_I.static_front_axle_load_n, rel=0.01
    )
    assert info["static_rear_axle_load_n"] == pytest.approx(
        TABLE_I.static_rear_axle_load_n, rel=0.01
    )


def test_one_contact_per_tyre_at_rest(plant):
    plant.reset(PlanarState(speed_mps=0.0))
    plant.step(100)
    assert plant.data.ncon == 4
    assert (plant.tyre_forces_body()[:, 2] > 4000).all()


# --- variants -----------------------------------------------------------------------
def _props(params: MujocoPlantParams):
    model = build_model("rwd_car", params)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, mass_properties(model, data), data


def test_variants_change_the_compiled_model():
    base_model, base, _ = _props(MujocoPlantParams())
    model, props, data = _props(
        MujocoPlantParams(
            friction_scale=0.8,
            rear_friction_scale=0.5,
            mass_scale=1.1,
            yaw_inertia_scale=1.2,
            cog_shift_m=0.1,
            cog_height_m=0.6,
            steering_bandwidth_hz=5.0,
        )
    )
    assert model.pair_friction[0, 0] == pytest.approx(0.8)
    assert model.pair_friction[2, 0] == pytest.approx(0.4)
    assert props.mass_kg == pytest.approx(1.1 * base.mass_kg)
    assert props.yaw_inertia_kgm2 == pytest.approx(1.2 * 1.1 * base.yaw_inertia_kgm2, rel=1e-6)
    assert props.cog_world_m[0] == pytest.approx(base.cog_world_m[0] + 0.1, abs=1e-6)
    assert props.cog_world_m[2] == pytest.approx(0.6, abs=1e-6)
    # the CoG sensor site follows the CoG
    assert data.site("cog").xpos == pytest.approx(props.cog_world_m, abs=1e-6)
    assert model.actuator("fl_steer").dynprm[0] == pytest.approx(1 / (2 * math.pi * 5.0))
    assert base_model.actuator("fl_steer").dynprm[0] == pytest.approx(1 / (2 * math.pi * 10.0))


def test_mass_variant_stays_at_design_ride_height_with_matching_loads():
    p = MujocoPlant(MujocoPlantParams(mass_scale=1.2, cog_shift_m=0.1))
    info = ch.model_info(p)
    m, a, b = 1.2 * TABLE_I.mass_kg, info["cog_to_front_axle_m"], info["cog_to_rear_axle_m"]
    assert a == pytest.approx(TABLE_I.cog_to_front_axle_m - 0.1, abs=1e-3)
    assert info["static_front_axle_load_n"] == pytest.approx(m * G * b / (a + b), rel=0.01)
    assert abs(p.data.qpos[7]) < 2e-3  # suspension near its design position


@pytest.mark.parametrize(
    "overrides",
    [
        {"friction_scale": 0.0},
        {"friction_scale": -1.0},
        {"mass_scale": "heavy"},
        {"mass_scale": True},
        {"cog_height_m": 5.0},
        {"cog_shift_m": 2.0},
        {"steering_bandwidth_hz": 0.0},
        {"steering_rate_limit_radps": -1.0},
        {"latency_s": -0.01},
        {"noise_speed_mps": math.nan},
        {"model": "../rwd_car"},
        {"tyre_slip_decay_per_s": 0.0},
    ],
)
def test_bad_parameters_raise_config_error(overrides):
    with pytest.raises(ConfigError):
        MujocoPlantParams(**overrides)


def test_impossible_inertia_and_unknown_model_raise_config_error():
    with pytest.raises(ConfigError, match="triangle"):
        build_model("rwd_car", MujocoPlantParams(yaw_inertia_scale=3.0))
    with pytest.raises(ConfigError, match="unknown MuJoCo model"):
        MujocoPlantParams(model="no_such_car")


# --- wrapper -------------------------------------------------------------------------
def test_reset_sets_the_planar_state_with_rolling_wheels(plant):
    state = PlanarState(
        20.0, -0.43, 0.4576, x_m=5.0, y_m=-3.0, heading_rad=1.0, road_wheel_angle_rad=-0.2894
    )
    plant.reset(state)
    assert plant.measure() == pytest.approx([20.0, -0.43, 0.4576], abs=1e-9)
    assert plant.position_m() == pytest.approx([5.0, -3.0], abs=1e-9)
    assert plant.heading_rad() == pytest.approx(1.0, abs=1e-4)
    assert plant.road_wheel_angle_rad() == pytest.approx(-0.2894, abs=1e-9)
    slips = plant.wheel_data()
    assert np.abs(slips.slip_ratio).max() < 1e-6
    # front slip of the paper's drift equilibrium is 0.112 rad, rear 0.459 rad
    assert slips.slip_angle_rad[:2].mean() == pytest.approx(0.112, abs=0.01)
    assert slips.slip_angle_rad[2:].mean() == pytest.approx(0.459, abs=0.01)
    assert (slips.normal_load_n > 4000).all()


def test_motor_torque_follows_the_controller_map(plant):
    motor = MotorParams()
    for speed, throttle in ((10.0, 50.0), (30.0, 80.0), (30.0, -40.0)):
        plant.reset(PlanarState(speed_mps=speed))
        w = plant.motor_speed_radps()  # the speed the first step's torque is computed from
        assert w == pytest.approx(speed * motor.gear_ratio / plant.rolling_radius_m[2])
        plant.apply(0.0, throttle)
        plant.step(1)
        expected = float(motor.motor_torque_nm(throttle, w))
        assert plant.motor_torque_nm() == pytest.approx(expected, rel=1e-9)
        assert plant.data.actuator_force[plant.model.actuator("motor").id] == pytest.approx(
            expected, rel=1e-9
        )


def test_steering_is_rate_limited_and_filtered():
    p = MujocoPlant(MujocoPlantParams(steering_rate_limit_radps=1.0))
    p.reset(PlanarState(speed_mps=10.0))
    p.apply(0.2, 0.0)
    p.step(50)
    assert 0.0 < p.road_wheel_angle_rad() < 1.0 * 0.05
    p.step(450)
    assert p.road_wheel_angle_rad() == pytest.approx(0.2, abs=2e-3)


def test_non_finite_state_or_command_raises_state_error(plant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    plant.reset(PlanarState(speed_mps=10.0))
    with pytest.raises(StateError, match="non-finite"):
        plant.apply(math.nan, 0.0)
    plant.data.qvel[0] = math.nan
    with pytest.raises(StateError, match="badqvel|non-finite"):
        plant.step(1)
    with pytest.raises(StateError):
        plant.reset(PlanarState(speed_mps=math.inf))
    plant.reset(PlanarState(speed_mps=10.0))  # usable again after a reset
    plant.step(10)


# --- characterisation ------------------------------------------------------------------
def test_launch_is_plausible_and_straight(plant):
    # 0-100 km/h only: the top speed (motor speed limit, ~61 m/s) takes 25 s, see plant-check
    result = manoeuvres.launch(plant, duration_s=10.0, stop_at_100=True)
    assert result.start_speed_mps == 0.0
    assert 4.0 < result.zero_to_100_kmh_s < 7.0
    assert result.lateral_drift_m < 0.01
    assert result.heading_change_rad < 1e-3


def test_max_lateral_acceleration_within_10_percent_of_mu_g(plant):
    result = manoeuvres.max_lateral_accel(plant, speed_mps=20.0)
    assert result.max_lateral_accel_mps2 == pytest.approx(
        TABLE_I.friction_coefficient * G, rel=0.10
    )


def test_power_oversteer_spins_and_the_same_turn_without_throttle_does_not(plant):
    spin = manoeuvres.power_oversteer(plant, hold_s=2.0)
    assert spin.lateral_accel_before_mps2 > 0.6 * G  # near the limit before the step
    assert spin.time_to_spin_s < 1.5  # measured 0.93 s (legacy tyre: 1.10 s)
    assert spin.spun
    calm = manoeuvres.power_oversteer(plant, throttle_pct=0.0, hold_s=2.0)
    assert not calm.spun


