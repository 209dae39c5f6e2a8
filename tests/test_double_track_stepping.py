"""The double-track plant's functions with the car's constants as parameters (one compiled
library for every perturbed car) give the baked car's numbers bit for bit: the
functions built with the car's numbers as constants (model.step_function(car, dt), the
plant's definition before), compiled or on CasADi's virtual machine (the fallback)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.double_track import model, stepping
from drift_testbed.plants.double_track.params import DoubleTrackPlantParams
from drift_testbed.plants.double_track.plant import DoubleTrackPlant

DT = 1e-3
# the nominal car, the perturbation catalogue's fields of this plant (COMMON + cog height,
# steering bandwidth) and some of the tyre's and the body's other numbers
CARS = [
    {},
    {"friction_scale": 0.83, "front_friction_scale": 0.9, "rear_friction_scale": 1.07},
    {"mass_scale": 1.13, "yaw_inertia_scale": 0.91, "cog_shift_m": 0.14},
    {"motor_torque_scale": 0.87, "cog_height_m": 0.61, "steering_bandwidth_hz": 6.5},
    {"friction_load_sensitivity": 0.0, "rolling_resistance_coefficient": 0.013,
     "track_width_m": 1.55, "relaxation_length_m": 0.42, "lateral_curvature_factor": -0.7,
     "longitudinal_curvature_factor": 0.0, "load_transfer_time_constant_s": 0.0},
]


def _bytes(v) -> bytes:
    return np.asarray(v, dtype=float).tobytes()


@pytest.mark.parametrize("fields", CARS, ids=lambda f: ",".join(f) or "nominal")
def test_the_parametric_functions_are_the_baked_cars_bit_for_bit(fields):
    params = DoubleTrackPlantParams(**fields)
    car = model.car(params)
    fns = stepping.functions(DT, car.motor)
    p = model.parameters(car)
    baked = {"step": model.step_function(car, DT), "wheels": model.wheel_function(car),
             "checks": stepping.check_function(car), "reset": stepping.reset_function(car)}
    rng = np.random.default_rng(1)
    plant = DoubleTrackPlant(params)
    for _ in _drive(plant):
        x = plant.state_vector()
        u = [rng.uniform(-0.6, 0.6), rng.uniform(-100.0, 100.0)]
        assert _bytes(fns[stepping.STEP](x, u, p)) == _bytes(baked["step"](x, u))
        assert _bytes(fns[stepping.WHEELS](x, p)) == _bytes(baked["wheels"](x))
        assert _bytes(fns[stepping.CHECKS](x, p)) == _bytes(baked["checks"](x))
        v = [x[3], x[4], x[5], x[model.IX["delta"]]]
        assert _bytes(fns[stepping.RESET](v, p)) == _bytes(baked["reset"](v))


def _command(k: int) -> tuple[float, float]:
    return 0.35 * np.sin(k / 45.0), 100.0 if k % 300 < 200 else -30.0


def _drive(plant: DoubleTrackPlant, samples: int = 600):
    """States of a drive that drifts, spins the rear wheels and lifts off the throttle."""
    plant.reset(PlanarState(speed_mps=14.0, sideslip_rad=-0.15, yaw_rate_radps=0.5))
    for k in range(samples):
        plant.apply(*_command(k))
        plant.step(10)
        yield k


def _baked_run(params: DoubleTrackPlantParams, samples: int) -> list[bytes]:
    """The same drive through the baked car's 10-step chunk (mapaccum, expanded): the
    plant's stepping before the parameter vector (no steering delay: the command is the
    target of every step)."""
    chunk = model.step_function(model.car(params), DT).mapaccum(
        "chunk", stepping.CHUNK).expand()
    plant = DoubleTrackPlant(params)
    list(_drive(plant, 0))  # the reset state (reset_function: the first test)
    x, out = plant.state_vector(), []
    for k in range(samples):
        steer, throttle = _command(k)
        u = np.array([[steer] * stepping.CHUNK, [throttle] * stepping.CHUNK])
        x = np.array(chunk(x, u))[:, -1]
        out.append(_bytes(x))
    return out


def test_the_plant_steps_as_the_baked_chunk_did_compiled_and_interpreted(monkeypatch):
    params = DoubleTrackPlantParams(**CARS[2])
    reference = _baked_run(params, 400)
    compiled = DoubleTrackPlant(params)
    runs = {"compiled": [_bytes(compiled.state_vector()) for _ in _drive(compiled, 400)]}
    if stepping.library(DT, model.car(params).motor) is None:
        pytest.skip("no C compiler: the plant runs interpreted (compared below)")
    assert compiled._many.__class__.__name__ == "CompiledFunction"
    monkeypatch.setattr(stepping, "library", lambda dt, motor: None)
    interpreted = DoubleTrackPlant(params)
    runs["interpreted"] = [_bytes(interpreted.state_vector()) for _ in _drive(interpreted, 400)]
    for name, run in runs.items():
        assert run == reference, name


def test_the_fallback_without_a_compiler_steps_as_the_baked_chunk(monkeypatch):
    monkeypatch.setattr(stepping, "library", lambda dt, motor: None)
    params = DoubleTrackPlantParams(**CARS[1])
    plant = DoubleTrackPlant(params)
    assert plant._many.__class__.__name__ == "BufferedFunction"
    assert [_bytes(plant.state_vector()) for _ in _drive(plant, 300)] == _baked_run(params, 300)


def test_every_perturbed_car_shares_one_set_of_functions_and_one_library():
    plants = [DoubleTrackPlant(DoubleTrackPlantParams(**f)) for f in CARS[:4]]
    motor = plants[0].car.motor
    assert all(p.car.motor == motor for p in plants)
    assert stepping.functions(DT, motor) is stepping.functions(DT, dataclasses.replace(motor))
    lib = stepping.library(DT, motor)
    if lib is None:
        pytest.skip("no C compiler")
    assert all(p._many._lib is lib._lib for p in plants)
    # each plant its own parameter vector: the cars differ
    cars = {tuple(p._many.inputs["car"]) for p in plants}
    assert len(cars) == len(plants)


def test_a_friction_step_is_the_stepped_cars_parameter_vector():
    """The stepped road is the same functions with mu x 0.7 (tests/test_friction_step.py
    checks the road changes at its time on every plant)."""
    params = DoubleTrackPlantParams(friction_step_time_s=1.0, friction_step_scale=0.7)
    plant = DoubleTrackPlant(params)
    if not hasattr(plant._many, "inputs"):
        pytest.skip("no C compiler")
    p0, p1 = (np.array(m[2].inputs["car"]) for m in plant._models)
    i = model.PARAMETER_FIELDS.index("mu_front")
    assert model.PARAMETER_FIELDS[i + 1] == "mu_rear"
    assert p1[i:i + 2] == pytest.approx(0.7 * p0[i:i + 2], rel=1e-15)
    assert np.delete(p1, [i, i + 1]).tolist() == np.delete(p0, [i, i + 1]).tolist()
