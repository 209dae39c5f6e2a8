"""The `commonroad` plant: CommonRoad's vehicle_dynamics_std behind the Plant API."""

import dataclasses
import json
import math

import numpy as np
import pytest
from vehiclemodels.utils import tire_model
from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std

from controller.errors import ConfigError, StateError
from drift_testbed import cli
from drift_testbed.plants import PlanarState, get_plant_spec, make_plant, plant_names
from drift_testbed.plants.commonroad import (
    CommonRoadPlant,
    CommonRoadPlantParams,
    axle_state,
    package_params,
)


def _hold(plant, v_ref):
    """Speed hold: drag feed-forward + P (the benchmark's)."""
    v = plant.speed_mps()
    drag = 0.5 * 1.2 * 0.5 * v * v
    ff = plant.motor.throttle_for_force(drag, max(v, 1.0))
    return float(np.clip(ff + 40.0 * (v_ref - v), -100.0, 100.0))


def _steady_turn(plant, speed, steer, seconds=3.0):
    plant.reset(PlanarState(speed_mps=speed))
    for _ in range(int(round(seconds / 0.01))):
        plant.apply(steer, _hold(plant, speed))
        plant.step(10)


def test_registered_and_listed(capsys):
    assert "commonroad" in plant_names()
    spec = get_plant_spec("commonroad")
    plant = make_plant("commonroad", seed=3)
    assert isinstance(plant, CommonRoadPlant)
    assert plant.label == "commonroad:std"
    assert plant.capabilities.wheel_data
    assert "front_friction" not in spec.supported_perturbations()
    assert {"friction", "mass", "cog_height_m", "steering_delay_s"} <= set(
        spec.supported_perturbations())
    assert cli.main(["list", "--plants"]) == 0
    assert "commonroad" in capsys.readouterr().out


def test_table_one_car_in_the_package_parameters():
    p = package_params(CommonRoadPlantParams())
    assert (p.m, p.I_z, p.a, p.b) == (1937.0, 1287.0, 1.347, 1.393)
    assert p.R_w == 0.33 and p.h_s == 0.5 and p.T_sb == 0.0 and p.T_se == 0.0
    assert p.tire.p_dx1 == 1.0 and p.tire.p_dy1 == 1.0
    assert p.tire.r_vy1 == p.tire.r_by3 == p.tire.r_hx1 == 0.0
    stock = package_params(CommonRoadPlantParams(tyre_mu=0.0, tyre_mirror_symmetric=False))
    assert stock.tire.p_dx1 == pytest.approx(1.1739)
    assert stock.tire.r_vy1 == pytest.approx(-0.027825)
    assert stock.tire.r_by3 == pytest.approx(-0.027856)
    assert stock.tire.r_hx1 == pytest.approx(0.0050722)
    q = package_params(CommonRoadPlantParams(mass_scale=1.1, yaw_inertia_scale=1.2,
                                             cog_shift_m=0.1, friction_scale=0.8))
    assert q.m == pytest.approx(1937 * 1.1) and q.I_z == pytest.approx(1287 * 1.1 * 1.2)
    assert (q.a, q.b) == (pytest.approx(1.247), pytest.approx(1.493))
    assert q.tire.p_dy1 == pytest.approx(0.8) and q.tire.p_ky1 == p.tire.p_ky1


@pytest.mark.parametrize("field, value", [
    ("front_friction_scale", 0.9), ("rear_friction_scale", 1.1), ("cog_height_m", -0.1),
    ("tyre_mu", 0.1), ("wheel_inertia_kgm2", 0.0), ("steering_bandwidth_hz", 0.0),
    ("steering_delay_s", -0.01), ("max_road_wheel_angle_rad", 2.0), ("drag_area_m2", -1.0),
    ("timestep_s", 0.0), ("tyre_mirror_symmetric", 1.0),
])
def test_invalid_fields_are_named(field, value):
    with pytest.raises(ConfigError, match=field):
        CommonRoadPlantParams(**{field: value})


def test_random_inputs_keep_the_state_finite():
    rng = np.random.default_rng(0)
    plant = CommonRoadPlant(seed=0)
    plant.reset(PlanarState(speed_mps=15.0))
    for _ in range(100):  # 10 s, new inputs every 0.1 s
        plant.apply(rng.uniform(-0.15, 0.15), rng.uniform(-30.0, 100.0))
        for _ in range(10):
            plant.step(10)
            assert np.all(np.isfinite(plant.state))
    assert plant.time_s == pytest.approx(10.0)
    assert plant.speed_mps() > 5.0


def test_launch_from_rest_goes_straight_with_the_mirror_symmetric_tyre():
    plant = CommonRoadPlant()
    plant.reset(PlanarState(speed_mps=0.0))
    plant.apply(0.0, 100.0)
    plant.step(3000)
    assert plant.speed_mps() > 15.0
    assert abs(plant.heading_rad()) < 1e-9 and abs(plant.position_m()[1]) < 1e-9
    w = plant.wheel_data()
    assert 0.02 < w.slip_ratio[1] < 0.15  # driven rear wheel slips, front rolls
    assert abs(w.slip_ratio[0]) < 0.01
    assert w.normal_load_n[1] > w.normal_load_n[0]  # load transfer to the rear


def test_stock_tyre_side_force_under_drive_yaws_the_car_left():
    """The stock tyre's r_vy1: ~0.03 F_z to the right on the driven rear axle at zero
    slip angle; on the free car the rear side-slips until its cornering force balances
    it and the car yaws left (documented in docs/plants/commonroad.md)."""
    plant = CommonRoadPlant(CommonRoadPlantParams(tyre_mirror_symmetric=False))
    plant.reset(PlanarState(speed_mps=10.0))
    plant.apply(0.0, 100.0)
    plant.step(2000)
    ax = plant.axle_state()
    t = plant.p.tire
    fy0, mu_y = tire_model.formula_lateral(0.0, 0, ax.normal_load_n[1], t)
    at_zero_alpha = tire_model.formula_lateral_comb(ax.slip[1], 0.0, 0, mu_y,
                                                    ax.normal_load_n[1], fy0, t)
    assert -400.0 < at_zero_alpha < -200.0
    assert 0.005 < plant.heading_rad() < 0.05  # left, a few tenths of a degree per second
    assert 0.05 < plant.position_m()[1] < 0.5


@pytest.mark.parametrize("symmetric", [True, False])
def test_left_and_right_power_slides_mirror_only_with_the_symmetric_tyre(symmetric):
    runs = []
    for sign in (1.0, -1.0):
        plant = CommonRoadPlant(CommonRoadPlantParams(tyre_mirror_symmetric=symmetric))
        _steady_turn(plant, 15.0, sign * 0.09, seconds=1.0)
        plant.apply(sign * 0.09, 100.0)
        plant.step(1000)
        runs.append(plant.state * [1, sign, sign, 1, sign, sign, sign, 1, 1])
    gap = np.abs(runs[0] - runs[1]).max()
    if symmetric:
        assert gap < 1e-9
    else:
        assert gap > 1e-3


def test_reset_sets_the_planar_state():
    plant = CommonRoadPlant()
    s = PlanarState(speed_mps=12.0, sideslip_rad=-0.1, yaw_rate_radps=0.2, x_m=3.0,
                    y_m=-4.0, heading_rad=0.5, road_wheel_angle_rad=0.05)
    plant.apply(0.3, 50.0)
    plant.step(100)
    plant.reset(s)
    assert plant.time_s == 0.0
    assert plant.speed_mps() == 12.0 and plant.sideslip_rad() == -0.1
    assert plant.yaw_rate_radps() == 0.2 and plant.heading_rad() == 0.5
    assert plant.position_m().tolist() == [3.0, -4.0]
    assert plant.road_wheel_angle_rad() == 0.05
    w = plant.wheel_data()
    assert np.allclose(w.slip_ratio, 0.0, atol=1e-12)  # wheels roll at the hub speeds
    np.testing.assert_array_equal(plant.measure(), [12.0, -0.1, 0.2])
    with pytest.raises(StateError):
        plant.reset(PlanarState(speed_mps=-1.0))
    with pytest.raises(StateError):
        plant.reset(PlanarState(speed_mps=5.0, sideslip_rad=2.0))


def test_friction_scale_lowers_the_steady_lateral_acceleration():
    ay = {}
    for fs in (1.0, 0.8):
        plant = CommonRoadPlant(CommonRoadPlantParams(friction_scale=fs))
        _steady_turn(plant, 20.0, 0.15)  # beyond the limit: the front axle saturates
        ay[fs] = plant.speed_mps() * plant.yaw_rate_radps()
    assert ay[1.0] > 8.5
    assert ay[0.8] == pytest.approx(0.8 * ay[1.0], rel=0.05)


def test_motor_torque_scale_and_mass_scale_act():
    def speed_after(**fields):
        plant = CommonRoadPlant(CommonRoadPlantParams(**fields))
        plant.reset(PlanarState(speed_mps=5.0))
        plant.apply(0.0, 100.0)
        plant.step(2000)
        return plant.speed_mps()

    base = speed_after()
    assert speed_after(motor_torque_scale=0.5) < base - 3.0
    assert speed_after(mass_scale=1.3) < base - 1.0


def test_cog_height_sets_the_load_transfer():
    loads = {}
    for h in (0.3, 0.6):
        plant = CommonRoadPlant(CommonRoadPlantParams(cog_height_m=h))
        plant.reset(PlanarState(speed_mps=10.0))
        plant.apply(0.0, 100.0)
        loads[h] = plant.wheel_data().normal_load_n
        assert loads[h].sum() == pytest.approx(1937 * 9.81)
    assert loads[0.6][1] - loads[0.3][1] == pytest.approx(1937 * 5.63 * 0.3 / 2.74, rel=0.01)


def test_steering_actuator_rate_limit_bandwidth_and_delay():
    plant = CommonRoadPlant()
    plant.reset(PlanarState(speed_mps=15.0))
    plant.apply(0.4, 0.0)
    plant.step(100)  # rate limit 2 rad/s: the filtered angle trails 0.2 rad
    assert 0.1 < plant.road_wheel_angle_rad() < 0.2
    plant.step(500)
    assert plant.road_wheel_angle_rad() == pytest.approx(0.4, abs=1e-4)
    plant.apply(1.0, 0.0)  # clamped to max_road_wheel_angle_rad
    plant.step(1000)
    assert plant.road_wheel_angle_rad() == pytest.approx(0.6, abs=1e-4)

    delayed = CommonRoadPlant(CommonRoadPlantParams(steering_delay_s=0.02))
    delayed.reset(PlanarState(speed_mps=15.0))
    delayed.apply(0.1, 0.0)
    delayed.step(20)
    assert delayed.road_wheel_angle_rad() == 0.0
    delayed.step(5)
    assert delayed.road_wheel_angle_rad() > 0.0

    slow = CommonRoadPlant(CommonRoadPlantParams(steering_bandwidth_hz=2.0))
    slow.reset(PlanarState(speed_mps=15.0))
    slow.apply(0.01, 0.0)  # small: the rate limit does not bind, first-order lag
    slow.step(int(round(1000 / (2 * math.pi * 2.0))))  # one time constant
    assert slow.road_wheel_angle_rad() == pytest.approx(0.01 * (1 - math.exp(-1)), rel=0.02)


def test_wheel_data_reproduce_the_package_accelerations():
    """Forces from wheel_data / axle_state are those vehicle_dynamics_std integrates."""
    plant = CommonRoadPlant()
    p = plant.p
    x = [0.0, 0.0, 0.08, 15.0, 0.3, 0.35, -0.2, 15.0 / 0.33, 1.15 * 15.0 / 0.33]
    accel = 4.0
    f = vehicle_dynamics_std(list(x), [0.0, accel], p)
    ax = axle_state(x, accel, p)
    (fxf, fxr), (fyf, fyr) = ax.longitudinal_force_n, ax.lateral_force_n
    delta, beta = x[2], x[6]
    d_v = (-fyf * math.sin(delta - beta) + fyr * math.sin(beta) + fxr * math.cos(beta)
           + fxf * math.cos(delta - beta)) / p.m
    dd_psi = (fyf * math.cos(delta) * p.a - fyr * p.b + fxf * math.sin(delta) * p.a) / p.I_z
    assert f[3] == pytest.approx(d_v, rel=1e-9)
    assert f[5] == pytest.approx(dd_psi, rel=1e-9)
    assert f[8] == pytest.approx((-p.R_w * fxr + p.m * p.R_w * accel) / p.I_y_w, rel=1e-9)


def test_wheel_data_conventions_in_a_left_turn():
    plant = CommonRoadPlant()
    _steady_turn(plant, 15.0, 0.05)
    w = plant.wheel_data()
    assert w.names == ("front", "rear") and w.in_contact.all()
    assert (w.slip_angle_rad > 0).all() and (w.lateral_force_n > 0).all()  # push left
    ay = plant.speed_mps() * plant.yaw_rate_radps()
    assert w.lateral_force_n.sum() == pytest.approx(1937 * ay, rel=0.05)


def test_flooring_it_in_a_limit_turn_power_oversteers():
    plant = CommonRoadPlant()
    _steady_turn(plant, 15.0, 0.09)  # ~0.72 g left turn
    assert abs(plant.sideslip_rad()) < 0.05
    plant.apply(0.09, 100.0)
    spun_at = None
    for _ in range(300):
        plant.step(10)
        if abs(plant.sideslip_rad()) > 0.5:
            spun_at = plant.time_s - 3.0
            break
    assert spun_at is not None and spun_at < 2.5
    # the same turn without the throttle step holds
    _steady_turn(plant, 15.0, 0.09, seconds=6.0)
    assert abs(plant.sideslip_rad()) < 0.05


def test_invalid_states_raise():
    plant = CommonRoadPlant()
    plant.reset(PlanarState(speed_mps=2.0))
    with pytest.raises(StateError, match="does not reverse"):
        for _ in range(300):
            plant.apply(0.0, -100.0)
            plant.step(10)
    with pytest.raises(StateError):
        plant.apply(math.nan, 0.0)
    spin = CommonRoadPlant()
    spin.reset(PlanarState(speed_mps=15.0, sideslip_rad=1.4, yaw_rate_radps=-2.0))
    with pytest.raises(StateError, match="sideslip"):
        spin.step(2000)


def test_run_paper_drift_on_commonroad(tmp_path):
    out = tmp_path / "run"
    code = cli.main(["run", "paper-drift", "--plant", "commonroad", "--set", "duration_s=8",
                     "--out", str(out), "--quiet", "--no-plots"])
    assert code == 0
    for name in ("metrics.json", "timeseries.csv", "states.npz"):
        assert (out / name).is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == "commonroad:std"
    assert metrics["activated_at_s"] is not None


def test_params_round_trip_through_dataclasses():
    params = CommonRoadPlantParams(cog_height_m=0.55, tyre_mu=0.0)
    again = CommonRoadPlantParams(**dataclasses.asdict(params))
    assert again == params
