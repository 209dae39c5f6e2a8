"""What every plant must do, as checks a plant author can run on their own plant.

Each check takes a PlantSpec (drift_testbed.plants.registry) and raises AssertionError
with a sentence saying what the plant did wrong. tests/test_plant_contract.py runs them
on every registered plant; a plug-in plant can run them in its own tests:

    from drift_testbed.plants.contract import CHECKS
    from drift_testbed.plants.registry import get_plant_spec
    for check in CHECKS:
        check(get_plant_spec("my-plant"))

The checks only use the Plant API (drift_testbed.plants.api) and the shared
perturbation fields of CommonPlantParams that a plant declares.
"""

from __future__ import annotations

import math

import numpy as np

from controller.errors import StateError
from drift_testbed.plants.api import PlanarState, Plant
from drift_testbed.plants.registry import PlantSpec

# a slalom at part throttle: moves every state of the car without leaving the envelope
_SLALOM_SAMPLES = 100


def _build(spec: PlantSpec, seed: int = 0, **fields) -> Plant:
    """The plant with these [plant] fields (only ever the perturbations it declares)."""
    try:
        params = spec.params_class(**fields)
    except TypeError as exc:
        raise AssertionError(f"{spec.name}: declares {sorted(fields)} but its settings "
                             f"do not take them ({exc})") from exc
    return spec.build(params, seed=seed)


def _declares(spec: PlantSpec, *perturbations: str) -> bool:
    """Whether the plant declares these perturbations (the others it may ignore)."""
    return all(p in spec.perturbations for p in perturbations)


def _steps_per_sample(plant: Plant) -> int:
    return max(1, int(round(0.01 / plant.timestep_s)))


def _slalom(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """(measurements, true [V, beta, r]) per 10 ms sample of a gentle slalom."""
    n = _steps_per_sample(plant)
    measured, truth = [], []
    for k in range(_SLALOM_SAMPLES):
        plant.apply(0.05 * math.sin(0.1 * k), 40.0)
        plant.step(n)
        measured.append(plant.measure())
        truth.append([plant.speed_mps(), plant.sideslip_rad(), plant.yaw_rate_radps()])
    return np.array(measured), np.array(truth)


def reset_sets_the_planar_state(spec: PlantSpec) -> None:
    plant = _build(spec)
    plant.reset(PlanarState(speed_mps=10.0))
    plant.apply(0.1, 50.0)
    plant.step(10 * _steps_per_sample(plant))
    s = PlanarState(speed_mps=12.0, sideslip_rad=-0.1, yaw_rate_radps=0.2, x_m=3.0,
                    y_m=-4.0, heading_rad=0.5)
    plant.reset(s)
    got = [plant.speed_mps(), plant.sideslip_rad(), plant.yaw_rate_radps(),
           *plant.position_m(), plant.heading_rad()]
    want = [s.speed_mps, s.sideslip_rad, s.yaw_rate_radps, s.x_m, s.y_m, s.heading_rad]
    # 1 mm/s, 0.1 mrad: a multibody plant may settle its suspension by that much
    assert np.allclose(got, want, atol=1e-3), (
        f"{spec.name}: reset to {want} gives [V, beta, r, x, y, psi] = {got}")
    assert plant.time_s == 0.0, f"{spec.name}: time_s is {plant.time_s} after reset, not 0"


def step_advances_time_by_whole_steps(spec: PlantSpec) -> None:
    plant = _build(spec)
    plant.reset(PlanarState(speed_mps=10.0))
    plant.step(7)
    assert math.isclose(plant.time_s, 7 * plant.timestep_s, rel_tol=1e-9), (
        f"{spec.name}: 7 steps of {plant.timestep_s} s advance time to {plant.time_s} s")


def same_seed_same_run_and_noise_only_in_the_measurement(spec: PlantSpec) -> None:
    """Same seed, same run; with measurement noise (if the plant declares it) a seed
    changes the measurements only."""
    noisy = _declares(spec, "noise_speed_mps", "noise_yaw_rate_radps")
    noise = {"noise_speed_mps": 0.1, "noise_yaw_rate_radps": 0.01} if noisy else {}

    def run(seed):
        plant = _build(spec, seed, **noise)
        plant.reset(PlanarState(speed_mps=15.0))
        return _slalom(plant)

    (ma, ta), (mb, tb), (mc, tc) = run(1), run(1), run(2)
    assert np.array_equal(ma, mb) and np.array_equal(ta, tb), (
        f"{spec.name}: the same seed gave two different runs")
    assert np.array_equal(ta, tc), f"{spec.name}: the noise seed changed the car's motion"
    if noisy:
        assert not np.array_equal(ma, mc), f"{spec.name}: two seeds gave the same noise"


def latency_delays_the_measurement(spec: PlantSpec) -> None:
    if not _declares(spec, "latency_s"):
        return
    plant = _build(spec, latency_s=0.1)
    plant.reset(PlanarState(speed_mps=5.0))
    plant.apply(0.0, 100.0)
    plant.step(30 * _steps_per_sample(plant))  # 0.3 s of full throttle
    assert plant.measure()[0] < plant.speed_mps() - 0.1, (
        f"{spec.name}: with latency_s = 0.1 the measured speed {plant.measure()[0]:.2f} "
        f"m/s is the current one {plant.speed_mps():.2f} m/s")


def non_finite_command_raises_state_error(spec: PlantSpec) -> None:
    """A NaN or infinite command raises StateError in apply() or the next step()."""
    plant = _build(spec)
    for cmd in ((math.nan, 0.0), (0.0, math.inf)):
        plant.reset(PlanarState(speed_mps=10.0))
        try:
            plant.apply(*cmd)
            plant.step(1)
        except StateError:
            continue
        raise AssertionError(f"{spec.name}: apply{cmd} and a step did not raise StateError")
    plant.reset(PlanarState(speed_mps=10.0))  # usable again
    plant.step(1)


def wheel_data_follow_the_conventions(spec: PlantSpec) -> None:
    """In a steady left turn the front tyres push left (slip angle and side force > 0)."""
    if not spec.capabilities.wheel_data:
        return
    plant = _build(spec)
    plant.reset(PlanarState(speed_mps=15.0))
    n = _steps_per_sample(plant)
    for _ in range(200):  # 2 s at a small left road-wheel angle
        plant.apply(0.03, 20.0)
        plant.step(n)
    w = plant.wheel_data()
    k = len(w.names)
    for field in ("slip_ratio", "slip_angle_rad", "normal_load_n", "longitudinal_force_n",
                  "lateral_force_n", "in_contact"):
        assert np.shape(getattr(w, field)) == (k,), f"{spec.name}: wheel_data.{field} shape"
    assert set(w.axles) == {"front", "rear"}, f"{spec.name}: wheel axles {w.axles}"
    assert w.axle_sum("lateral_force_n", "front") > 0.0, (
        f"{spec.name}: front side force {w.axle_sum('lateral_force_n', 'front'):.0f} N in "
        "a left turn (left is +)")
    assert w.axle_mean("slip_angle_rad", "front") > 0.0, (
        f"{spec.name}: front slip angle in a left turn is not > 0")
    assert (np.asarray(w.normal_load_n) >= 0.0).all(), f"{spec.name}: negative tyre load"


CHECKS = (
    reset_sets_the_planar_state,
    step_advances_time_by_whole_steps,
    same_seed_same_run_and_noise_only_in_the_measurement,
    latency_delays_the_measurement,
    non_finite_command_raises_state_error,
    wheel_data_follow_the_conventions,
)
