"""Every plant under test (the built-ins and the repository's example plant; installed
plug-ins with DRIFT_TESTBED_TEST_PLUGINS=1) keeps the Plant contract
(drift_testbed.plants.contract): the same checks a plug-in plant's author runs on theirs.
The checks can fail: the example plant, broken on purpose, fails each of them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from plant_scope import example_plant_spec, plant_specs_under_test, registered_plant_names

from controller.vehicle import VehicleParams
from drift_testbed.plants import (
    DelayedNoisySensor,
    FrictionStep,
    PlanarState,
    contract,
    get_plant_spec,
    make_plant,
)
from drift_testbed.plants.contract import CHECKS, applies, check_plant
from drift_testbed.plants.timing import plant_real_time_factor

CASES = [(spec, check) for spec in plant_specs_under_test() for check in CHECKS
         if applies(check, spec)]


@pytest.mark.parametrize("spec, check", CASES,
                         ids=[f"{s.name}-{c.__name__}" for s, c in CASES])
def test_plant_keeps_the_contract(spec, check, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    check(spec)


def test_every_check_runs_on_some_plant():
    ran = {c.__name__ for _s, c in CASES}
    assert ran == {c.__name__ for c in CHECKS}


def test_the_example_declares_what_it_models_and_nothing_else():
    spec = example_plant_spec()
    assert spec.unmodelled_fields() == ("cog_shift_m",)
    assert spec.capabilities.friction_step and not spec.capabilities.wheel_data


def test_the_example_is_its_own_car_not_the_controllers_model():
    """[vehicle] tells the controller about the car; it must not change the plant."""
    spec = example_plant_spec()

    def run(vehicle):
        plant = spec.build(vehicle=vehicle)
        plant.reset(PlanarState(speed_mps=15.0))
        plant.apply(0.05, 60.0)
        plant.step(500)
        return [plant.speed_mps(), plant.sideslip_rad(), plant.yaw_rate_radps()]

    assert run(VehicleParams()) == run(VehicleParams(friction_coefficient=0.5, mass_kg=1000.0))
    own = spec.build(spec.params_class(friction_coefficient=0.5))
    own.reset(PlanarState(speed_mps=15.0))
    own.apply(0.05, 60.0)
    own.step(500)
    assert own.speed_mps() != run(VehicleParams())[0]  # its own parameters do


# --- the checks fail on a plant that ignores what it declares ----------------------------

def _broken_example(name: str, after_init=None, **methods):
    """The example plant with some of its behaviour replaced: methods, and
    after_init(plant, params, seed) run at the end of its __init__."""
    spec = example_plant_spec()
    base = spec.plant_class

    def init(self, params, *, vehicle, seed=0):
        base.__init__(self, params, vehicle=vehicle, seed=seed)
        if after_init is not None:
            after_init(self, params, seed)

    broken = type(name, (base,), {"__init__": init, **methods})
    return dataclasses.replace(spec, name=name, plant_class=broken)


def _sensor_without(*fields):
    """after_init: the sensor built as if these fields were 0 (the plant ignores them)."""
    def after_init(plant, params, seed):
        ignored = dataclasses.replace(params, **{f: 0.0 for f in fields})
        plant._sensor = DelayedNoisySensor(ignored, plant.timestep_s, seed)
    return after_init


def test_a_plant_that_ignores_its_latency_fails():
    spec = _broken_example("no-latency", _sensor_without("latency_s"))
    with pytest.raises(AssertionError, match="no-latency: with latency_s = 0.1 the measured"):
        contract.latency_delays_the_measurement(spec)
    with pytest.raises(AssertionError, match=r"without an effect .*latency_s = 0.02"):
        contract.every_declared_perturbation_has_an_effect(spec)


def test_a_plant_that_ignores_its_sideslip_noise_fails():
    spec = _broken_example("no-beta-noise", _sensor_without("noise_sideslip_rad"))
    with pytest.raises(AssertionError, match="no-beta-noise: noise_sideslip_rad = 0.01 gives "
                                             "a measurement error of standard deviation 0"):
        contract.each_noise_perturbs_its_own_channel(spec)


def test_noise_on_the_wrong_channel_fails():
    def measure(self):
        y = self._sensor.read(self._s[:3])
        y[1] += y[0] - self._s[0]  # the speed noise leaks into beta
        return y

    spec = _broken_example("leaky-noise", measure=measure)
    with pytest.raises(AssertionError, match="leaky-noise: noise_speed_mps alone perturbs "
                                             "the other channels"):
        contract.each_noise_perturbs_its_own_channel(spec)


def test_a_plant_that_ignores_its_friction_step_fails():
    def never(plant, params, seed):
        plant._friction_step = FrictionStep(dataclasses.replace(
            params, friction_step_time_s=None, friction_step_scale=1.0))

    spec = _broken_example("dry-forever", never)
    with pytest.raises(AssertionError, match="dry-forever: friction_step_scale = 0.7 at 1 s "
                                             "moves .* only after the step"):
        contract.friction_step_changes_the_road_at_its_time(spec)


def test_a_friction_step_that_comes_early_fails():
    def early(plant, params, seed):
        if params.friction_step_time_s is not None:
            plant._friction_step = FrictionStep(dataclasses.replace(
                params, friction_step_time_s=0.5))

    spec = _broken_example("early-rain", early)
    with pytest.raises(AssertionError, match="early-rain: the friction step at 1 s changed "
                                             "the run before it"):
        contract.friction_step_changes_the_road_at_its_time(spec)


def test_a_plant_that_ignores_its_mass_fails():
    def forget_mass(plant, params, seed):
        plant.m = params.mass_kg  # mass_scale forgotten (the tyre limits keep it)

    spec = _broken_example("weightless", forget_mass)
    with pytest.raises(AssertionError, match="weightless: with mass_scale = 1.2 the car "
                                             "accelerates at"):
        contract.mass_slows_the_acceleration(spec)


def test_a_reversed_slip_ratio_fails():
    spec = get_plant_spec("double-track")

    def wheel_data(self):
        w = spec.plant_class.wheel_data(self)
        return dataclasses.replace(w, slip_ratio=-np.asarray(w.slip_ratio))

    broken = dataclasses.replace(spec, name="backwards", plant_class=type(
        "Backwards", (spec.plant_class,), {"wheel_data": wheel_data}))
    with pytest.raises(AssertionError, match="backwards: at full throttle the rear slip "
                                             "ratio is -"):
        contract.wheel_data_follow_the_conventions(broken)


def test_a_broken_reset_fails_with_a_sentence():
    spec = get_plant_spec("single-track")
    cls = spec.plant_class

    class Broken(cls):
        def reset(self, state):
            super().reset(type(state)(speed_mps=state.speed_mps + 1.0))

    broken = dataclasses.replace(spec, name="broken", plant_class=Broken)
    with pytest.raises(AssertionError, match="broken: reset to"):
        contract.reset_sets_the_planar_state(broken)


def test_check_plant_runs_what_applies_and_lists_every_failure():
    ran = check_plant(example_plant_spec())
    assert "latency_delays_the_measurement" in ran
    assert "wheel_data_follow_the_conventions" not in ran  # the example has no wheel data
    spec = _broken_example("deaf", _sensor_without(
        "latency_s", "noise_speed_mps", "noise_sideslip_rad", "noise_yaw_rate_radps"))
    with pytest.raises(AssertionError) as err:
        check_plant(spec)
    lines = str(err.value).splitlines()
    assert lines[0] == f"deaf fails 4 of {len(ran)} contract checks:"
    assert [line.split(":")[0] for line in lines[1:]] == [
        "same_seed_same_run_and_noise_only_in_the_measurement",
        "every_declared_perturbation_has_an_effect", "latency_delays_the_measurement",
        "each_noise_perturbs_its_own_channel"]


# the pytest helper a plug-in author uses, on the example
test_the_pytest_helper_runs_the_contract = contract.contract_tests(example_plant_spec())


# --- what the contract cannot see: each built-in plant's whole internal state -------------
# (the contract's checks see [V, beta, r]; each plant's own full state is its own API)
FULL_STATE = {
    "mujoco": lambda plant: np.array(plant.data.qpos),
    "double-track": lambda plant: plant.state_vector(),
    "commonroad": lambda plant: np.array(plant.state),
}


@pytest.mark.parametrize("name", sorted(FULL_STATE))
def test_same_seed_same_internal_state_and_noise_only_in_the_measurement(name):
    spec = get_plant_spec(name)
    params = spec.params_class(noise_speed_mps=0.1, noise_yaw_rate_radps=0.01, latency_s=0.02,
                               steering_delay_s=0.02)

    def run(seed: int):
        plant = make_plant(name, params, seed=seed)
        plant.reset(PlanarState(speed_mps=15.0))
        measured = []
        for k in range(100):
            plant.apply(0.05 * math.sin(0.1 * k), 40.0)
            plant.step(10)
            measured.append(plant.measure())
        return np.array(measured), FULL_STATE[name](plant)

    (a, xa), (b, xb), (c, xc) = run(1), run(1), run(2)
    assert np.array_equal(a, b) and np.array_equal(xa, xb)
    assert np.array_equal(xa, xc)  # the noise seed touches the measurement only
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("name", registered_plant_names())
def test_the_real_time_factor_benchmark_runs(name):
    # speed is measured by `drift-testbed bench` and the benchmarks, never asserted here
    # (the machine is shared): this checks that the one benchmark works on every plant
    assert 0 < plant_real_time_factor(name, duration_s=0.5) < math.inf
