"""Plant perturbations (both plants) and the CI robustness set on the MuJoCo plant."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from plant_scope import registered_plant_specs

from controller.errors import ConfigError
from controller.model import tyre_forces
from controller.vehicle import VehicleParams
from drift_testbed.plants import get_plant_spec, perturbations
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.single_track import (
    SingleTrackPlant,
    SingleTrackPlantParams,
    plant_vehicle,
)
from drift_testbed.scenario import load

ROOT = Path(__file__).parent.parent
SHORT = Path(__file__).parent / "data" / "short-drift.toml"
START = PlanarState(speed_mps=15.0, sideslip_rad=-0.1, yaw_rate_radps=0.3)


def _trajectory(plant: SingleTrackPlant, steps: int = 400) -> np.ndarray:
    plant.reset(START)
    plant.apply(0.06, 40.0)
    out = []
    for _ in range(steps // 10):
        plant.step(10)
        out.append(plant.measure())
    return np.array(out)


# --- perturbation table ----------------------------------------------------------------------

@pytest.mark.parametrize("spec", registered_plant_specs(), ids=lambda s: s.name)
def test_every_declared_perturbation_maps_to_a_valid_plant_field(spec):
    for p in spec.supported_perturbations().values():
        lo, hi = p.default_range
        for value in (lo, hi, p.nominal):
            sc = load(str(SHORT), p.overrides(value), plant=spec.name)
            assert getattr(sc.plant, p.key) == pytest.approx(p.plant_value(value))
            # the controller's model is untouched by any perturbation
            assert sc.vehicle == load(str(SHORT)).vehicle
        # the nominal value maps to the plant's default: no perturbation
        defaults = spec.params_class()
        if p.key != "cog_height_m":  # the MuJoCo default None means "the model's 0.50 m"
            assert p.plant_value(p.nominal) == getattr(defaults, p.key)


def test_payload_maps_to_mass_scale_of_the_1937_kg_car():
    p = perturbations.get("payload_kg")
    assert p.overrides(193.7) == ["plant.mass_scale=1.1"]


def test_mujoco_only_perturbations_are_refused_on_the_single_track_plant():
    with pytest.raises(ConfigError, match="not supported by plant 'single-track'"):
        perturbations.overrides_for("steering_delay_s", 0.01, get_plant_spec("single-track"))


def test_docs_describe_every_perturbation():
    text = (ROOT / "docs" / "robustness.md").read_text()
    for p in perturbations.PERTURBATIONS.values():
        assert f"| {p.name} |" in text and f"plant.{p.key}" in text


# --- single-track plant perturbations ------------------------------------------------------

def test_default_params_integrate_the_nominal_vehicle():
    vp = VehicleParams()
    front, rear = plant_vehicle(vp, SingleTrackPlantParams())
    assert front is rear and front == vp


def test_a_per_axle_friction_plant_steps_the_model_with_that_friction():
    # the plant's split front/rear friction is the model's own mu argument, so its car
    # is still the controller's model, with each axle's friction scaled
    plant = SingleTrackPlant(SingleTrackPlantParams(front_friction_scale=0.9),
                             vehicle=VehicleParams())
    vp = VehicleParams()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = (rng.uniform(5, 25), rng.uniform(-0.6, 0.6), rng.uniform(-1, 1),
             rng.uniform(-0.2, 0.2), rng.uniform(0.0, 100.0))
        fxr = vp.motor.rear_force_n(x[4], x[0])
        expected = [float(f) for f in tyre_forces(*x[:4], fxr, vp, (0.9, 1.0))]
        got = np.asarray(plant._forces.function(list(x))).ravel()[:5]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("params, equivalent", [
    ({"friction_scale": 0.8}, {"friction_coefficient": 0.8}),
    ({"front_friction_scale": 0.9, "rear_friction_scale": 0.9}, {"friction_coefficient": 0.9}),
    ({"mass_scale": 1.1}, {"mass_kg": 1937.0 * 1.1, "yaw_inertia_kgm2": 1287.0 * 1.1}),
    ({"yaw_inertia_scale": 1.2}, {"yaw_inertia_kgm2": 1287.0 * 1.2}),
    ({"cog_shift_m": 0.1}, {"cog_to_front_axle_m": 1.247, "cog_to_rear_axle_m": 1.493}),
])
def test_plant_scales_equal_a_plant_built_from_the_perturbed_vehicle(params, equivalent):
    perturbed = SingleTrackPlant(SingleTrackPlantParams(**params), vehicle=VehicleParams())
    reference = SingleTrackPlant(vehicle=dataclasses.replace(VehicleParams(), **equivalent))
    np.testing.assert_allclose(_trajectory(perturbed), _trajectory(reference), rtol=1e-9)
    # the plant's nominal vehicle (what a controller would be given) is unchanged
    assert perturbed.vehicle == VehicleParams()


def test_motor_torque_scale_scales_the_rear_force_map():
    front, _ = plant_vehicle(VehicleParams(), SingleTrackPlantParams(motor_torque_scale=0.8))
    for v in (5.0, 20.0, 40.0):
        assert float(front.motor.rear_force_n(70.0, v)) == pytest.approx(
            0.8 * float(VehicleParams().motor.rear_force_n(70.0, v)))


def test_less_rear_grip_than_front_makes_the_plant_oversteer():
    # 40 % throttle in a turn: nominal grip settles near beta = 0, 20 % less rear grip
    # lets the rear slide out (measured beta -0.86 rad after 1 s; 15 % less: -0.036, as
    # the throttle's load transfer gives the rear 0.8 kN more load, controller.model)
    nominal = _trajectory(SingleTrackPlant(), 1000)
    loose = _trajectory(SingleTrackPlant(params=SingleTrackPlantParams(
        rear_friction_scale=0.8)), 1000)
    assert abs(nominal[-1, 1]) < 0.05
    assert abs(loose[-1, 1]) > 0.2 and abs(loose[-1, 2]) > 3 * abs(nominal[-1, 2])


def test_noise_is_seeded_and_latency_delays_the_measurement():
    noisy = SingleTrackPlantParams(noise_speed_mps=0.1, noise_sideslip_rad=0.01,
                                   noise_yaw_rate_radps=0.02)
    a = _trajectory(SingleTrackPlant(noisy, seed=4), 1500)
    b = _trajectory(SingleTrackPlant(noisy, seed=4), 1500)
    np.testing.assert_array_equal(a, b)
    truth = _trajectory(SingleTrackPlant(), 1500)
    std = (a - truth).std(axis=0)
    np.testing.assert_allclose(std, [0.1, 0.01, 0.02], rtol=0.35)
    other = _trajectory(SingleTrackPlant(noisy, seed=5), 1500)
    assert not np.array_equal(a, other)
    # 20 ms latency = the truth two controller samples (20 plant steps) earlier
    late = _trajectory(SingleTrackPlant(params=SingleTrackPlantParams(latency_s=0.02)), 1500)
    np.testing.assert_allclose(late[2:], truth[:-2], rtol=1e-12)


def test_single_track_params_keep_the_mujoco_bounds():
    with pytest.raises(ConfigError, match="mass_scale"):
        SingleTrackPlantParams(mass_scale=0.1)
    with pytest.raises(ConfigError, match="motor_torque_scale"):
        SingleTrackPlantParams(motor_torque_scale=0.0)


# --- the CI robustness set (MuJoCo plant, controller nominal) ----------------------------------

def paper_drift_cut() -> list[str]:
    """Overrides cutting paper-drift to its approach, first hold, release and handover.

    Built from the scenario file itself, so the set always tests paper-drift's current
    [nmpc], [supervisor], start speed and first hold level (whatever tuning they got):
    approach until t1 (full throttle, activation), hold level L for 8 s (scored over
    the last 6 s), wheel back to 0 over 2 s with the pedal released over 1 s, 4 s more
    for the supervisor's dwell and handover.
    """
    d = load("paper-drift").driver
    t1, level = d.steer_time_s[1], d.steer_wheel_rad[1]
    approach = d.throttle_pct[0]
    return [f"duration_s={t1 + 14.0}",
            f"driver.steer_time_s=[0.0, {t1}, {t1 + 8.0}, {t1 + 10.0}]",
            f"driver.steer_wheel_rad=[0.0, {level}, {level}, 0.0]",
            f"driver.throttle_time_s=[0.0, {t1 - 0.01}, {t1}, {t1 + 8.0}, {t1 + 9.0}]",
            f"driver.throttle_pct=[{approach}, {approach}, 100.0, 100.0, 0.0]"]


def test_paper_drift_cut_keeps_one_scored_hold_and_the_controller():
    full, cut = load("paper-drift"), load("paper-drift", paper_drift_cut())
    assert cut.nmpc == full.nmpc and cut.supervisor == full.supervisor
    assert cut.initial_speed_mps == full.initial_speed_mps
    t1 = full.driver.steer_time_s[1]
    assert cut.driver.steer(t1 + 4.0) == full.driver.steer(t1 + 4.0)
    assert cut.driver.throttle(t1 + 4.0) == 100.0 and cut.driver.throttle(t1 + 9.5) == 0.0


ROBUSTNESS_SET = [("friction", 0.8), ("friction", 1.0), ("mass", 0.9), ("mass", 1.1)]
# Measured failures of the current controller (see docs/robustness.md), kept as strict
# xfails so they turn into failures the day the controller meets them. Judged by drift-v1.
# mass x 1.1 passes since the yaw-rate soft limit (wheel spread 2.2 rad before it, 0.54
# after); on mu x 0.8 the road's lower grip is learnt only after the initiation, and the
# drift settles slowly towards the request (main 8f78ebd: hold 0.050, settling 4.8 s;
# before the observer's hand-over to the friction estimate: hold 0.067, settling 5.5 s,
# throttle spread 25.8 %).
KNOWN_FAILURES: dict[tuple[str, float], str] = {
    ("friction", 0.8): "settling 3.36 s > 3 (hold 0.037 rad: the road's grip is learnt only "
                       "once the slide is steady, after the initiation)",
}


@pytest.fixture(scope="module")
def robustness_rows(tmp_path_factory):
    from drift_testbed.scenario import resolve
    from drift_testbed.sweep import parse_vary, run_sweep

    out = tmp_path_factory.mktemp("robustness")
    rows = {}
    # one pool worker per sweep: a spawned worker costs ~2 s of imports, and the test
    # session already runs on every core
    for name in ("friction", "mass"):
        values = ",".join(str(v) for n, v in ROBUSTNESS_SET if n == name)
        res = run_sweep(resolve("paper-drift"), [parse_vary(f"{name}={values}")], out / name,
                        base_overrides=paper_drift_cut(), workers=1, plots=False,
                        sweep_plots=False)
        assert not res.lost
        for r in res.rows:
            rows[(name, r[name])] = r
    return rows


@pytest.mark.slow
# one xdist worker for the cases: the module-scoped sweeps are then run once
@pytest.mark.xdist_group("robustness")
@pytest.mark.parametrize("case", [
    pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[c]))
    if c in KNOWN_FAILURES else c for c in ROBUSTNESS_SET], ids=lambda c: f"{c[0]}={c[1]}")
def test_drift_is_held_under_plant_mismatch(robustness_rows, case):
    r = robustness_rows[case]
    assert r["success"], (f"{case}: {r['failure_reason']} (hold beta RMS "
                          f"{r['hold_sideslip_rms_error_rad']}, spun out {r['spun_out']})")
