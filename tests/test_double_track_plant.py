"""The double-track plant: registry, Plant contract, tyre law, open-loop characterisation."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

from controller.errors import ConfigError, StateError
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed import cli
from drift_testbed.characterise import double_track as ch
from drift_testbed.characterise import manoeuvres, tyres
from drift_testbed.plants import get_plant_spec, make_plant, plant_names
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.double_track import DoubleTrackPlant, DoubleTrackPlantParams, model

TABLE_I = VehicleParams()
G = TABLE_I.gravity_mps2
# documented in docs/plants/double-track.md (pure lateral slip at the static loads)
FRONT_PEAK_SLIP_RAD = 0.143
REAR_PEAK_SLIP_RAD = 0.115


@pytest.fixture(scope="module")
def plant() -> DoubleTrackPlant:
    return DoubleTrackPlant()


# --- registry --------------------------------------------------------------------------
def test_registered_and_listed(capsys):
    assert "double-track" in plant_names()
    spec = get_plant_spec("double-track")
    assert spec.plant_timestep_s(DoubleTrackPlantParams(timestep_s=0.0005)) == 0.0005
    assert spec.capabilities.wheel_data and not spec.capabilities.contact_coverage
    assert {"friction", "cog_height_m", "steering_delay_s"} <= set(spec.supported_perturbations())
    assert cli.main(["list", "--plants"]) == 0
    assert "double-track" in capsys.readouterr().out
    p = make_plant("double-track", seed=3)
    assert isinstance(p, DoubleTrackPlant) and p.label == "double-track"


@pytest.mark.parametrize("field, value", [("timestep_s", 0.01), ("track_width_m", 0.0),
                                          ("lateral_curvature_factor", 1.0),
                                          ("friction_load_sensitivity", -0.1),
                                          ("steering_bandwidth_hz", math.nan)])
def test_bad_parameters_raise_config_error(field, value):
    with pytest.raises(ConfigError, match=field):
        DoubleTrackPlantParams(**{field: value})


# --- Plant contract ----------------------------------------------------------------------
def test_ten_seconds_of_random_inputs_stay_finite():
    rng = np.random.default_rng(0)
    p = DoubleTrackPlant()
    p.reset(PlanarState(speed_mps=15.0))
    for k in range(1000):
        if k % 20 == 0:
            delta, throttle = rng.uniform(-0.6, 0.6), rng.uniform(-100.0, 100.0)
        p.apply(delta, throttle)
        p.step(10 if k % 7 else 3)  # also the single-step path
        assert np.isfinite(p.state_vector()).all()
    w = p.wheel_data()
    for field in ("slip_ratio", "slip_angle_rad", "normal_load_n", "longitudinal_force_n",
                  "lateral_force_n"):
        assert np.isfinite(getattr(w, field)).all()


def test_single_steps_equal_the_fused_chunk():
    a, b = DoubleTrackPlant(), DoubleTrackPlant()
    for p in (a, b):
        p.reset(PlanarState(speed_mps=12.0, yaw_rate_radps=0.2))
        p.apply(0.1, 60.0)
    a.step(10)
    for _ in range(10):
        b.step(1)
    np.testing.assert_allclose(a.state_vector(), b.state_vector(), rtol=1e-12, atol=1e-12)
    assert a.time_s == b.time_s == pytest.approx(0.01)


def test_reset_sets_the_planar_state_with_rolling_wheels(plant):
    state = PlanarState(20.0, -0.43, 0.4576, x_m=5.0, y_m=-3.0, heading_rad=1.0,
                        road_wheel_angle_rad=-0.2894)
    plant.reset(state)
    assert plant.measure() == pytest.approx([20.0, -0.43, 0.4576], abs=1e-12)
    assert plant.position_m() == pytest.approx([5.0, -3.0])
    assert plant.heading_rad() == 1.0 and plant.time_s == 0.0
    assert plant.road_wheel_angle_rad() == pytest.approx(-0.2894)
    w = plant.wheel_data()
    assert np.abs(w.slip_ratio).max() < 1e-12  # rolling at the hub speeds
    # the paper's drift equilibrium: front slip 0.112 rad, rear 0.459 rad (single track)
    assert w.slip_angle_rad[:2].mean() == pytest.approx(0.112, abs=0.01)
    assert w.slip_angle_rad[2:].mean() == pytest.approx(0.459, abs=0.01)
    # tyres relaxed to that motion: lateral forces already act
    assert (w.lateral_force_n > 1000).all() and w.in_contact.all()
    # loads carry the steady turn's lateral transfer (to the right wheels) and add up
    assert w.normal_load_n.sum() == pytest.approx(TABLE_I.mass_kg * G, rel=1e-9)
    assert w.normal_load_n[1] > w.normal_load_n[0] and w.normal_load_n[3] > w.normal_load_n[2]


def test_at_rest_the_car_stays_at_rest():
    p = DoubleTrackPlant()
    p.reset(PlanarState(speed_mps=0.0, x_m=1.0))
    p.step(1000)
    assert np.abs(p.state_vector()[3:18]).max() == 0.0 and p.position_m()[0] == 1.0


def test_non_finite_state_or_command_raises_state_error(plant):
    plant.reset(PlanarState(speed_mps=10.0))
    with pytest.raises(StateError, match="non-finite"):
        plant.apply(math.nan, 0.0)
    with pytest.raises(StateError):
        plant.reset(PlanarState(speed_mps=math.inf))
    plant._x[4] = math.nan
    with pytest.raises(StateError, match="non-finite state .*vy"):
        plant.step(1)
    with pytest.raises(StateError, match="speed"):
        plant.reset(PlanarState(speed_mps=120.0))
    plant.reset(PlanarState(speed_mps=10.0))  # usable again after a reset
    plant.step(10)


def test_steering_delay_rate_limit_and_bandwidth():
    p = DoubleTrackPlant(DoubleTrackPlantParams(steering_delay_s=0.02))
    p.reset(PlanarState(speed_mps=10.0))
    p.apply(0.2, 0.0)
    p.step(20)
    assert p.road_wheel_angle_rad() == 0.0  # still the old command
    p.step(50)  # 50 ms of a 2 rad/s rack: at most 0.1 rad, lagging behind it
    assert 0.0 < p.road_wheel_angle_rad() < 2.0 * 0.05
    p.step(500)
    assert p.road_wheel_angle_rad() == pytest.approx(0.2, abs=1e-6)
    left, right = (float(v) for v in model.ackermann(0.2, p.car))
    assert left > 0.2 > right  # the inner (left) wheel steers more
    cot = 1 / math.tan(0.2)
    half = 0.5 * p.car.track_width_m / p.car.wheelbase_m
    assert 1 / math.tan(left) == pytest.approx(cot - half)
    assert 1 / math.tan(right) == pytest.approx(cot + half)


def test_motor_through_the_open_differential():
    p = DoubleTrackPlant()
    p.reset(PlanarState(speed_mps=10.0))
    motor = MotorParams()
    w = p.motor_speed_radps()
    assert w == pytest.approx(10.0 * motor.gear_ratio / 0.33)
    p.apply(0.0, 50.0)
    p.step(1)
    # one step from rolling: tyre forces are still ~0, so the rear pair's mean speed
    # rises by the carrier torque over both wheels plus the rotor at the carrier
    torque = motor.gear_ratio * float(motor.motor_torque_nm(50.0, w))
    inertia = 2 * 1.2 + 0.03 * motor.gear_ratio ** 2
    spin = p.wheel_spin_radps()
    mean_gain = spin[2:].mean() - 10.0 / 0.33
    assert mean_gain == pytest.approx(torque / inertia * 0.001, rel=0.02)
    assert spin[2] == pytest.approx(spin[3], rel=1e-9)  # straight: equal split


# --- tyre law ------------------------------------------------------------------------------
def test_tyre_law_matches_table_i_and_the_documented_peaks(plant):
    curves = ch.tyre_curve(plant)
    front, rear = curves["front"], curves["rear"]
    assert front.cornering_stiffness_npr == pytest.approx(132e3, rel=1e-6)
    assert rear.cornering_stiffness_npr == pytest.approx(158e3, rel=1e-6)
    assert front.lateral_peak_n == pytest.approx(front.load_n, rel=1e-6)  # D = mu F_z
    assert front.lateral_peak_slip_rad == pytest.approx(FRONT_PEAK_SLIP_RAD, abs=0.002)
    assert rear.lateral_peak_slip_rad == pytest.approx(REAR_PEAK_SLIP_RAD, abs=0.002)
    for c in (front, rear):
        assert c.longitudinal_peak_slip_ratio == pytest.approx(0.116, abs=0.002)
        assert c.slip_stiffness_n == pytest.approx(25.0 * c.load_n, rel=1e-5)
        assert 0.8 < c.lateral_at_half_rad_share < 0.95


def test_combined_force_never_exceeds_mu_fz(plant):
    k = plant.car
    kappa, tana, fz = ca.SX.sym("k", 4), ca.SX.sym("t", 4), ca.SX.sym("f", 4)
    fx, fy, mu = model.tyre_forces(kappa, tana, fz, k)
    f = ca.Function("f", [kappa, tana, fz], [ca.sqrt(fx * fx + fy * fy) / (mu * fz), mu])
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(3000):
        ratio, mu_i = (np.asarray(v).ravel() for v in f(
            rng.uniform(-1.5, 20.0, 4) * rng.choice([1e-3, 0.1, 1.0], 4),
            np.tan(rng.uniform(-1.5, 1.5, 4)), rng.uniform(100.0, 12e3, 4)))
        worst = max(worst, ratio.max())
        assert (mu_i > 0).all()
    assert 0.95 < worst <= 1.0 + 1e-12
    # and along a power-oversteer spin, wheel by wheel
    p = DoubleTrackPlant()
    p.reset(PlanarState(speed_mps=15.0, yaw_rate_radps=0.4))
    p.apply(0.09, 100.0)
    for _ in range(100):
        p.step(10)
        w = p.wheel_data()
        limit = p.friction_coefficients() * w.normal_load_n
        assert (np.hypot(w.longitudinal_force_n, w.lateral_force_n) <= limit * (1 + 1e-12)).all()


def test_axle_cornering_stiffness_and_front_peak_from_a_ramp_steer(plant):
    sweep = tyres.lateral_sweep(plant, 20.0, wheelbase_m=plant.car.wheelbase_m)
    assert sweep.front.cornering_stiffness_npr == pytest.approx(132e3, rel=0.10)
    assert sweep.rear.cornering_stiffness_npr == pytest.approx(158e3, rel=0.10)
    # the car understeers: the front axle passes its peak, near the tyre law's (peak as
    # tyres.py defines it: where the plateau within 1 % of the maximum starts; measured
    # 0.118 rad against the law's 0.120 at 20 m/s)
    assert sweep.front.reached_peak
    alpha = np.linspace(0.0, 0.4, 4001)
    law = ch.pure_lateral_force(plant, "front", alpha)
    plateau_start = alpha[np.flatnonzero(law >= tyres.PLATEAU * law.max())[0]]
    assert sweep.front.peak_slip_angle_rad == pytest.approx(plateau_start, abs=0.02)


def test_linear_range_matches_the_single_track_yaw_gain_of_table_i():
    # r = V delta / (L + K V^2), K = m / L (b / C_f - a / C_r): the car is Table I
    # in the linear range (measured: -0.7 % at 20 m/s; load sensitivity and the
    # drive slip of the speed hold make the rest)
    vp = TABLE_I
    length = vp.wheelbase_m
    gradient = vp.mass_kg / length * (vp.cog_to_rear_axle_m / vp.front_cornering_stiffness_npr
                                      - vp.cog_to_front_axle_m / vp.rear_cornering_stiffness_npr)
    p = DoubleTrackPlant()
    p.reset(PlanarState(speed_mps=20.0))
    hold = manoeuvres.SpeedHold(20.0)
    for _ in range(500):
        p.apply(0.01, hold(p, manoeuvres.sample_time(p)))
        p.step(manoeuvres.SAMPLE_STEPS)
    assert p.yaw_rate_radps() == pytest.approx(20.0 * 0.01 / (length + gradient * 400.0),
                                               rel=0.02)


def test_half_and_one_millisecond_steps_agree_on_a_spin():
    def run(dt: float) -> np.ndarray:
        p = DoubleTrackPlant(DoubleTrackPlantParams(timestep_s=dt))
        p.reset(PlanarState(speed_mps=15.0, yaw_rate_radps=0.4))
        out = []
        for k in range(200):
            p.apply(0.09 if k < 100 else -0.1, 100.0 if k > 30 else 20.0)
            p.step(int(round(0.01 / dt)))
            out.append((p.speed_mps(), p.sideslip_rad(), p.yaw_rate_radps()))
        return np.array(out)

    fine, coarse = run(0.0005), run(0.001)
    assert abs(fine[-1, 1]) > 1.0  # it did spin
    assert np.abs(fine - coarse).max() < 0.01


# --- characterisation -------------------------------------------------------------------------
def test_straight_launch_does_not_yaw(plant):
    result, rear = ch.launch(plant, duration_s=8.0)
    assert 5.0 < result.zero_to_100_kmh_s < 8.0
    assert result.lateral_drift_m < 1e-9 and result.heading_change_rad < 1e-9
    assert result.max_abs_yaw_rate_radps < 1e-9
    assert rear.max_slip_ratio > 1.0  # full throttle from rest spins the rear wheels


def test_power_oversteer_in_a_limit_turn(plant):
    spin, rear = ch.power_oversteer(plant, hold_s=2.0)
    assert spin.lateral_accel_before_mps2 > 0.6 * G
    assert spin.spun and rear.time_to_wheel_spin_s < spin.time_to_spin_s
    calm, _ = ch.power_oversteer(plant, throttle_pct=0.0, hold_s=2.0)
    assert not calm.spun and calm.max_abs_sideslip_rad < 0.05


def test_friction_scale_lowers_the_steady_lateral_acceleration(plant):
    nominal = manoeuvres.max_lateral_accel(plant, speed_mps=20.0, max_steer_rad=0.2)
    wet = manoeuvres.max_lateral_accel(
        DoubleTrackPlant(DoubleTrackPlantParams(friction_scale=0.8)), speed_mps=20.0,
        max_steer_rad=0.2)
    assert nominal.max_lateral_accel_mps2 == pytest.approx(G, rel=0.10)
    assert wet.max_lateral_accel_mps2 < 0.85 * nominal.max_lateral_accel_mps2


def test_perturbations_reach_the_car():
    k = DoubleTrackPlant(DoubleTrackPlantParams(
        mass_scale=1.1, yaw_inertia_scale=1.2, cog_shift_m=0.1, front_friction_scale=0.9,
        rear_friction_scale=0.8, motor_torque_scale=0.5, cog_height_m=0.6)).car
    assert k.mass_kg == pytest.approx(1937.0 * 1.1)
    assert k.yaw_inertia_kgm2 == pytest.approx(1287.0 * 1.1 * 1.2)
    assert (k.a_m, k.b_m) == pytest.approx((1.247, 1.493))
    assert (k.mu_front, k.mu_rear) == pytest.approx((0.9, 0.8))
    assert k.motor_scale == 0.5 and k.cog_height_m == 0.6
    # more CoG height: more load transfer in the same launch
    loads = []
    for h in (0.4, 0.6):
        p = DoubleTrackPlant(DoubleTrackPlantParams(cog_height_m=h))
        p.reset(PlanarState(speed_mps=10.0))
        p.apply(0.0, 50.0)
        p.step(500)
        loads.append(p.wheel_data().normal_load_n[2:].sum())
    assert loads[1] > loads[0] > TABLE_I.static_rear_axle_load_n


# --- closed loop ----------------------------------------------------------------------------
@pytest.mark.slow
def test_paper_drift_runs_on_the_double_track_plant(tmp_path):
    out = tmp_path / "pd"
    code = cli.main(["run", "paper-drift", "--plant", "double-track", "--set", "duration_s=8",
                     "--out", str(out), "--quiet", "--no-plots"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # measured: the controller takes the drift at the full-throttle step and the run ends
    assert metrics["termination"] == "completed" and metrics["activated_at_s"] is not None
    assert (out / "timeseries.csv").stat().st_size > 0
    assert (out / "states.npz").stat().st_size > 0
