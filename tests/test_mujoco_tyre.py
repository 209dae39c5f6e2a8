"""The calibrated MuJoCo contact tyre against its target figures, the legacy tyre, and the
contact-coverage count.

The figures (plant-check on the calibrated car, docs/plants/mujoco.md): C front
124-133 kN/rad and rear 155-158 kN/rad at 8-30 m/s, front peak 1.0 mu F_z at 0.079 rad,
rear 0.97 mu F_z at 0.068 rad, longitudinal peak at slip ratio 0.052. The asserts are the
target limits (C +/- 20 % of Table I, peak +/- 10 % of mu F_z at 0.06-0.20 rad, slip
ratio 0.03-0.20): physics is deterministic, so a failure is a real change of the tyre.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.vehicle import VehicleParams
from drift_testbed.characterise import manoeuvres, tyres
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.plant import MujocoPlant

# one xdist worker for the module: its module-scoped fixtures (the tyre characterisations) are
# built once, not once per worker
pytestmark = pytest.mark.xdist_group("mujoco-tyre")

TABLE_I = VehicleParams()
C_TARGET = {"front": TABLE_I.front_cornering_stiffness_npr,
            "rear": TABLE_I.rear_cornering_stiffness_npr}


def stiffness_sweep(plant, speed, ramp_speedup=1.0):
    """plant-check's ramp steer, stopped at 0.6 mu F_z (the stiffness comes from below half
    the peak). A faster ramp reads the calibrated front axle 11 % soft at 8 m/s (111 instead
    of 124 kN/rad): only the legacy test, whose limits are coarse, uses one."""
    top, rate = tyres.default_steer_range(speed, TABLE_I.wheelbase_m)
    return tyres.lateral_sweep(plant, speed, max_steer_rad=top,
                               steer_rate_radps=ramp_speedup * rate, to_half_peak=True)


@pytest.fixture(scope="module")
def plant() -> MujocoPlant:
    return MujocoPlant()


@pytest.fixture(scope="module")
def legacy() -> MujocoPlant:
    return MujocoPlant(MujocoPlantParams(tyre="legacy"))


@pytest.fixture(scope="module")
def sweep_20(plant) -> tyres.LateralSweep:
    return tyres.lateral_sweep(plant, 20.0)


# --- calibrated tyre: lateral --------------------------------------------------------------
@pytest.mark.parametrize("axle", ["front", "rear"])
def test_cornering_stiffness_at_20_mps_is_table_i(sweep_20, axle):
    c = getattr(sweep_20, axle).cornering_stiffness_npr
    assert c == pytest.approx(C_TARGET[axle], rel=0.20)


@pytest.mark.parametrize("speed", [8.0, 30.0])
def test_cornering_stiffness_does_not_grow_with_speed(plant, sweep_20, speed):
    # the ends of the target's 8-30 m/s range; the legacy tyre's C grows ~3.7x over it
    s = stiffness_sweep(plant, speed)
    for axle in ("front", "rear"):
        c = getattr(s, axle).cornering_stiffness_npr
        assert c == pytest.approx(C_TARGET[axle], rel=0.20)
        assert c == pytest.approx(getattr(sweep_20, axle).cornering_stiffness_npr, rel=0.10)


def test_front_peak_is_mu_fz_at_a_passenger_tyre_slip_angle(sweep_20):
    front = sweep_20.front
    assert front.reached_peak
    assert front.peak_over_mu_fz == pytest.approx(1.0, abs=0.10)
    assert 0.06 <= front.peak_slip_angle_rad <= 0.20


def test_rear_peak_is_mu_fz_at_a_passenger_tyre_slip_angle():
    # more front grip, so that the ramp steer saturates the rear (pure lateral slip)
    grippy_front = MujocoPlant(tyres.rear_sweep_params(MujocoPlantParams()))
    rear = tyres.lateral_sweep(grippy_front, 20.0).rear
    assert rear.reached_peak
    assert rear.peak_over_mu_fz == pytest.approx(1.0, abs=0.10)
    assert 0.06 <= rear.peak_slip_angle_rad <= 0.20
    assert max(rear.slip_angle_rad) > 0.3  # the plateau really was swept


# --- calibrated tyre: longitudinal and combined ----------------------------------------------
def test_longitudinal_force_peaks_at_a_real_slip_ratio(plant):
    curve = tyres.longitudinal_sweep(plant)
    assert curve.reached_peak
    assert 0.03 <= curve.peak_slip_ratio <= 0.20
    assert curve.peak_force_over_load == pytest.approx(1.0, abs=0.05)
    # the driven wheels creep in proportion to the force before the peak: the throttle ramp
    # (just under the rear axle's grip) ends at a slip ratio of a few percent, not ~0
    drive = np.array([k for k, d in zip(curve.slip_ratio, curve.drive, strict=True) if d])
    assert 0.02 < drive[-1] < 0.20


def test_power_oversteer_stays_in_the_friction_circle_and_in_contact(plant):
    spin = manoeuvres.power_oversteer(plant)
    assert spin.spun
    assert spin.max_force_over_mu_fz <= 1.0 + 1e-6
    # a spinning inner rear wheel (open differential, slip ratio > 5) must not hop
    assert min(plant.contact_coverage().values()) >= 0.995


def test_damping_schedule_is_k_over_speed(plant):
    plant.reset(PlanarState(speed_mps=20.0))
    k = plant.tyre.k
    vx = np.abs(plant.tyre._vx)
    np.testing.assert_allclose(plant.tyre.damping(), k / vx, rtol=1e-12)
    np.testing.assert_allclose(-plant.model.pair_solreffriction[:, 1], k / vx, rtol=1e-12)
    plant.reset(PlanarState(speed_mps=0.5))  # clamped at 2 m/s near rest
    np.testing.assert_allclose(plant.tyre.damping(), k / 2.0, rtol=1e-12)


# --- legacy tyre ---------------------------------------------------------------------------
def test_legacy_tyre_is_the_old_car(legacy):
    m = legacy.model
    assert m.opt.impratio == 10.0
    np.testing.assert_array_equal(m.pair_solreffriction, [[-0.0, -30.0]] * 4)
    np.testing.assert_array_equal(m.pair_solimp[:, 0], [0.9] * 4)
    assert legacy.tyre is None
    assert legacy.label == "mujoco:rwd_car:legacy-tyre"


def test_legacy_cornering_stiffness_grows_with_speed(legacy):
    c10, c20 = stiffness_sweep(legacy, 10.0, 2.0), stiffness_sweep(legacy, 20.0, 2.0)
    for axle in ("front", "rear"):
        lo, hi = (getattr(s, axle).cornering_stiffness_npr for s in (c10, c20))
        assert hi / lo > 1.6  # measured 2.1 / 1.8: close to proportional to speed
        assert hi > 2.5 * C_TARGET[axle]  # measured 3.6 / 3.4 x Table I


def test_legacy_sliding_contacts_chatter(legacy):
    manoeuvres.power_oversteer(legacy)
    assert min(legacy.contact_coverage().values()) < 0.9  # measured 0.67


# --- contact coverage ----------------------------------------------------------------------
def test_contact_coverage_counts_the_steps_each_tyre_touched(plant):
    plant.reset(PlanarState(speed_mps=10.0))
    assert plant.contact_coverage() == {"fl": 1.0, "fr": 1.0, "rl": 1.0, "rr": 1.0}
    plant.step(200)
    assert plant.contact_coverage() == {"fl": 1.0, "fr": 1.0, "rl": 1.0, "rr": 1.0}
    # drop the car from 5 cm: airborne for ~0.1 s (free fall), counted on every wheel
    plant.reset(PlanarState(speed_mps=10.0))
    plant.data.qpos[2] += 0.05
    airborne = 0
    for _ in range(300):
        airborne += not plant.wheel_data().in_contact[0]
        plant.step(1)
    share = plant.contact_coverage()
    assert 0.15 < 1.0 - share["fl"] < 0.5
    assert share["fl"] == pytest.approx(1.0 - airborne / 300, abs=2 / 300)
    assert plant.capabilities.contact_coverage


# --- settings -------------------------------------------------------------------------------
def test_tyre_setting_is_validated():
    with pytest.raises(ConfigError, match="MujocoPlantParams.tyre"):
        MujocoPlantParams(tyre="pacejka")
    with pytest.raises(ConfigError, match="tyre_slip_decay_per_s"):
        MujocoPlantParams(tyre_slip_decay_per_s=10.0)  # a constant b is the legacy tyre
    params = MujocoPlantParams(tyre="legacy", tyre_slip_decay_per_s=10.0)
    assert MujocoPlant(params).model.pair_solreffriction[0, 1] == -10.0


def test_normal_loads_are_smooth_in_a_drift(plant):
    # the paper's drift equilibrium (rear slip 0.46 rad, sliding): after the 50 ms the
    # suspension needs to settle from the reset, measured max step-to-step change 26-45 N
    # (legacy tyre: loads jump between 0 and 20 kN, contact on 16-88 % of the steps)
    plant.reset(PlanarState(20.0, -0.43, 0.4576, road_wheel_angle_rad=-0.2894))
    plant.apply(-0.2894, 45.4)
    plant.step(50)
    loads = []
    for _ in range(250):
        plant.step(1)
        loads.append(plant.wheel_data().normal_load_n)
    assert np.abs(np.diff(loads, axis=0)).max() < 200.0
    assert min(plant.contact_coverage().values()) == 1.0


def test_legacy_tyre_reproduces_the_old_paper_drift():
    # the car before the calibrated tyre, bit for bit: the shipped controller holds
    # paper-drift on it too while its tyres chatter. Pinned to today's defaults (hold
    # 0.0407 rad, handed back at 34.02 s; before the observer's hand-over to the friction
    # estimate: 0.0402 rad, 34.01 s; before the yaw-rate soft limit: 0.0338 rad,
    # 33.91 s; before the lateral friction estimate: 0.0281 rad,
    # 34.15 s; before the rear load transfer: 0.0393 rad, 34.58 s; before the sliding
    # tyre: 0.0357 rad, 34.44 s; the old tuning: 0.0388 rad, 34.89 s), as tightly as
    # before: a change of the legacy car or of the controller shows here.
    from drift_testbed.runs.drift import run_drift
    from drift_testbed.scenario import load

    m = run_drift(load("paper-drift", ['plant.tyre="legacy"'])).metrics
    assert m["plant"] == "mujoco:rwd_car:legacy-tyre"
    assert m["hold_sideslip_rms_error_rad"] == pytest.approx(0.0407, abs=5e-4)
    assert m["deactivated_at_s"] == pytest.approx(34.02)
    assert min(m["contact_coverage"].values()) < 0.5  # measured 0.46 on the rear left
    # measured 0.0107 (0.0106 before the hand-over, 0.0108 before the yaw-rate soft limit,
    # 0.0096 before the lateral
    # friction estimate, 0.0103 before the rear
    # load transfer, 0.0098 before the sliding tyre, 0.0105 with the old tuning), about
    # the targets' 0.01 criterion; the calibrated tyre's paper-drift: 5e-5 rad/s
    assert m["hold_yaw_rate_roughness_radps"] == pytest.approx(0.0107, abs=5e-4)
