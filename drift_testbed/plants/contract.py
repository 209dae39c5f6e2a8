"""What every plant must do, as checks a plant author runs on their own plant.

Each check takes a PlantSpec (drift_testbed.plants.registry) and raises AssertionError
with a sentence saying what the plant did wrong. A check that does not apply to a plant
(a perturbation or capability it does not declare) is skipped: `applies(check, spec)`.

    # one call: every check that applies, all failures in one AssertionError
    from drift_testbed.plants.contract import check_plant
    check_plant("my-car")

    # in the plug-in's own tests: one pytest case per check (skips show what is not
    # declared)
    from drift_testbed.plants.contract import contract_tests
    test_my_car_keeps_the_plant_contract = contract_tests("my-car")

    # from a shell
    python -m drift_testbed.plants.contract my-car

The checks (docs/plugins.md lists them with their tolerances):
- reset sets the planar state and time 0; step(n) advances time by n steps;
- the same seed gives the same run, noise changes the measurement only;
- every declared perturbation has an effect (at the far end of its default range the
  car's motion or its measurement differs from the nominal run);
- latency_s delays the measurement; each noise_* field perturbs its own channel with
  that standard deviation and no other; mass (mass_scale) slows the acceleration;
- the friction step changes nothing before its time and the car's motion and tyre
  forces after it, and reset restores the road;
- apply() refuses a NaN or infinite command with StateError;
- wheel_data follows the WheelData conventions (left turn: front slip angle and side
  force > 0; full throttle: the rear wheels' slip ratio > 0).

The checks only use the Plant API (drift_testbed.plants.api) and the shared fields of
CommonPlantParams that the plant declares it models.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

import numpy as np

from controller.errors import ConfigError, StateError
from drift_testbed.plants.api import PlanarState, Plant
from drift_testbed.plants.common import FRICTION_STEP_FIELDS
from drift_testbed.plants.registry import PlantSpec, get_plant_spec

# the contract's manoeuvre: 3 s of a 0.8 Hz, 0.08 rad road-wheel slalom at 50 % throttle
# from 15 m/s, one sample every 10 ms. Up to 0.6 g: it moves every state and reaches
# the tyres' nonlinear range without leaving the envelope of any built-in plant.
_SLALOM_SAMPLES = 300
_SLALOM_AMPLITUDE_RAD = 0.08
_SLALOM_FREQUENCY_HZ = 0.8
_SLALOM_THROTTLE_PCT = 50.0
# A perturbation "has an effect" when it moves [V, beta, r] (m/s, rad, rad/s) by more
# than this somewhere in the manoeuvre. A plant that ignores a field gives 0 exactly
# (runs are deterministic); on the built-in plants the smallest effect measured is 14x
# this (CommonRoad, cog_shift_m = -0.1 m: 0.0145 m/s).
EFFECT_MIN = 1e-3
# noise: the standard deviation over the manoeuvre's 300 samples is within this factor
# of the declared one (its sampling error is 4 %: 0.7-1.3 is 7 sigma)
NOISE_STD_TOLERANCE = 0.3
# mass: a 1.2 x heavier car accelerates at most this share of the nominal car's (on a
# straight at 30 % throttle, below the traction limit: 1 / 1.2 = 0.83 if drag is small;
# the built-ins give 0.83-0.84)
HEAVIER_ACCELERATION_MAX_SHARE = 0.95
# the friction step of the checks: at 1 s, every tyre's mu x 0.7 (a wet patch)
_STEP_TIME_S, _STEP_SCALE = 1.0, 0.7


def _build(spec: PlantSpec, seed: int = 0, **fields) -> Plant:
    """The plant with these [plant] fields (only ever fields it declares it models)."""
    try:
        params = spec.params_class(**fields)
    except TypeError as exc:
        raise AssertionError(f"{spec.name}: declares {sorted(fields)} but its settings "
                             f"do not take them ({exc})") from exc
    except ConfigError as exc:
        raise AssertionError(f"{spec.name}: its settings refuse {fields}, which it "
                             f"declares: {exc}") from exc
    return spec.build(params, seed=seed)


def _declares(spec: PlantSpec, *perturbations: str) -> bool:
    """Whether the plant declares every one of these perturbations."""
    return all(p in spec.supported_perturbations() for p in perturbations)


def _steps_per_sample(plant: Plant) -> int:
    return max(1, int(round(0.01 / plant.timestep_s)))


def _truth(plant: Plant) -> list[float]:
    return [plant.speed_mps(), plant.sideslip_rad(), plant.yaw_rate_radps()]


class _Run:
    """One run of the manoeuvre: per 10 ms sample the measurement, the true [V, beta, r]
    and (wheels) the lateral tyre force per axle; `stopped` is the StateError that ended
    it early, if one did (the arrays then end there)."""

    def __init__(self, measured, truth, forces, stopped):
        self.measured, self.truth = np.array(measured), np.array(truth)
        self.forces = np.array(forces) if forces is not None else None
        self.stopped: StateError | None = stopped

    @property
    def both(self) -> np.ndarray:
        return np.concatenate([self.measured, self.truth], axis=1)

    def same_as(self, other: _Run) -> bool:
        return (np.array_equal(self.measured, other.measured)
                and np.array_equal(self.truth, other.truth))


def _slalom(spec: PlantSpec, plant: Plant, *, wheels: bool = False,
            may_stop: bool = False) -> _Run:
    """The manoeuvre from a reset at 15 m/s. A StateError ends it early if may_stop (a
    perturbed car may leave its model); otherwise it is a contract failure."""
    plant.reset(PlanarState(speed_mps=15.0))
    n = _steps_per_sample(plant)
    measured, truth, forces = [], [], ([] if wheels else None)
    stopped = None
    for k in range(_SLALOM_SAMPLES):
        t = 0.01 * k
        plant.apply(_SLALOM_AMPLITUDE_RAD * math.sin(2 * math.pi * _SLALOM_FREQUENCY_HZ * t),
                    _SLALOM_THROTTLE_PCT)
        try:
            plant.step(n)
        except StateError as exc:
            if not may_stop:
                raise AssertionError(
                    f"{spec.name}: the contract's manoeuvre (15 m/s, a 0.08 rad "
                    f"{_SLALOM_FREQUENCY_HZ:g} Hz slalom at 50 % throttle) stopped the "
                    f"nominal plant: {exc}") from exc
            stopped = exc
            break
        measured.append(plant.measure())
        truth.append(_truth(plant))
        if wheels:
            w = plant.wheel_data()
            forces.append([w.axle_sum("lateral_force_n", "front"),
                           w.axle_sum("lateral_force_n", "rear")])
    return _Run(measured, truth, forces, stopped)


def _far_value(p) -> float:
    """The end of a perturbation's default range farthest from its nominal value."""
    lo, hi = p.default_range
    return max((lo, hi), key=lambda v: abs(v - p.nominal))


# --- the checks ---------------------------------------------------------------------------

def _always(spec: PlantSpec) -> bool:
    return True


def contract_check(applies: Callable[[PlantSpec], bool] = _always, needs: str = ""):
    """Mark a function as a contract check: `applies(spec)` says whether it applies,
    `needs` says what it needs in words (the skip reason)."""

    def mark(check):
        check.applies = applies
        check.needs = needs
        return check

    return mark


@contract_check()
def reset_sets_the_planar_state(spec: PlantSpec) -> None:
    """reset(state) puts the car in that state (within 1 mm/s, 0.1 mrad) at time 0."""
    plant = _build(spec)
    plant.reset(PlanarState(speed_mps=10.0))
    plant.apply(0.1, 50.0)
    plant.step(10 * _steps_per_sample(plant))
    s = PlanarState(speed_mps=12.0, sideslip_rad=-0.1, yaw_rate_radps=0.2, x_m=3.0,
                    y_m=-4.0, heading_rad=0.5)
    plant.reset(s)
    got = [*_truth(plant), *plant.position_m(), plant.heading_rad()]
    want = [s.speed_mps, s.sideslip_rad, s.yaw_rate_radps, s.x_m, s.y_m, s.heading_rad]
    # 1 mm/s, 0.1 mrad: a multibody plant may settle its suspension by that much
    assert np.allclose(got, want, atol=1e-3), (
        f"{spec.name}: reset to {want} gives [V, beta, r, x, y, psi] = {got}")
    assert plant.time_s == 0.0, f"{spec.name}: time_s is {plant.time_s} after reset, not 0"


@contract_check()
def step_advances_time_by_whole_steps(spec: PlantSpec) -> None:
    """step(7) advances time_s by 7 timestep_s."""
    plant = _build(spec)
    plant.reset(PlanarState(speed_mps=10.0))
    plant.step(7)
    assert math.isclose(plant.time_s, 7 * plant.timestep_s, rel_tol=1e-9), (
        f"{spec.name}: 7 steps of {plant.timestep_s} s advance time to {plant.time_s} s")


_NOISES = ("noise_speed_mps", "noise_sideslip_rad", "noise_yaw_rate_radps")


@contract_check()
def same_seed_same_run_and_noise_only_in_the_measurement(spec: PlantSpec) -> None:
    """Same seed, same run; with the measurement noise the plant declares, another seed
    changes the measurements only; without noise or latency, measure() is the state."""
    declared = [n for n in _NOISES if _declares(spec, n)]
    noise = {n: 0.01 for n in declared}

    def run(seed, **fields) -> _Run:
        return _slalom(spec, _build(spec, seed, **fields))

    a, b, c = run(1, **noise), run(1, **noise), run(2, **noise)
    assert a.same_as(b), f"{spec.name}: the same seed gave two different runs"
    assert np.array_equal(a.truth, c.truth), (
        f"{spec.name}: the noise seed changed the car's motion")
    if declared:
        assert not np.array_equal(a.measured, c.measured), (
            f"{spec.name}: two seeds gave the same noise")
    clean = run(2)
    assert np.array_equal(clean.measured, clean.truth), (
        f"{spec.name}: without noise or latency measure() is not [V, beta, r] (largest "
        f"difference {np.abs(clean.measured - clean.truth).max():.3g})")


def _declares_any(spec: PlantSpec) -> bool:
    return bool(spec.supported_perturbations())


@contract_check(_declares_any, "declared perturbations")
def every_declared_perturbation_has_an_effect(spec: PlantSpec) -> None:
    """At the far end of its default range, each declared perturbation moves the car's
    motion or its measurement by more than EFFECT_MIN somewhere in the manoeuvre."""
    nominal = _slalom(spec, _build(spec)).both
    dead = []
    for p in spec.supported_perturbations().values():
        value = _far_value(p)
        run = _slalom(spec, _build(spec, **{p.key: p.plant_value(value)}), may_stop=True)
        if run.stopped is not None:
            continue  # the perturbed car left the plant's model: the field acted
        effect = float(np.max(np.abs(run.both - nominal)))
        if not effect > EFFECT_MIN:
            dead.append(f"{p.name} = {value:g} (plant.{p.key} = {p.plant_value(value):g}) "
                        f"moves [V, beta, r] by {effect:.2g} only")
    assert not dead, (f"{spec.name}: declared perturbations without an effect (> "
                      f"{EFFECT_MIN:g}): {'; '.join(dead)}")


@contract_check(lambda spec: _declares(spec, "latency_s"), "the perturbation latency_s")
def latency_delays_the_measurement(spec: PlantSpec) -> None:
    """With latency_s = 0.1 s, measure() returns the state of 0.1 s ago (1 mm/s)."""
    plant = _build(spec, latency_s=0.1)
    plant.reset(PlanarState(speed_mps=5.0))
    n = _steps_per_sample(plant)
    history = []
    for _ in range(30):  # 0.3 s of full throttle
        plant.apply(0.0, 100.0)
        plant.step(n)
        history.append(plant.speed_mps())
    lag = int(round(0.1 / (n * plant.timestep_s)))
    measured = plant.measure()[0]
    assert measured < plant.speed_mps() - 0.1, (
        f"{spec.name}: with latency_s = 0.1 the measured speed {measured:.2f} m/s is the "
        f"current one {plant.speed_mps():.2f} m/s")
    assert abs(measured - history[-1 - lag]) < 1e-3, (
        f"{spec.name}: with latency_s = 0.1 the measured speed {measured:.3f} m/s is not "
        f"the speed 0.1 s ago, {history[-1 - lag]:.3f} m/s")


def _declares_noise(spec: PlantSpec) -> bool:
    return any(_declares(spec, n) for n in _NOISES)


@contract_check(_declares_noise, "a noise_* perturbation")
def each_noise_perturbs_its_own_channel(spec: PlantSpec) -> None:
    """Each declared noise_* field alone: the measurement of its channel minus the state
    has that standard deviation (within NOISE_STD_TOLERANCE) and about zero mean; the
    other channels are the state."""
    for channel, name in enumerate(_NOISES):
        if not _declares(spec, name):
            continue
        std = spec.supported_perturbations()[name].default_range[1]
        run = _slalom(spec, _build(spec, seed=3, **{name: std}))
        residual = run.measured - run.truth
        got = float(np.std(residual[:, channel]))
        assert abs(got / std - 1.0) <= NOISE_STD_TOLERANCE, (
            f"{spec.name}: {name} = {std:g} gives a measurement error of standard "
            f"deviation {got:.3g}")
        mean = float(np.mean(residual[:, channel]))
        # the mean of 300 samples has a standard error of std / 17: 0.3 std is 5 of them
        assert abs(mean) <= 0.3 * std, (
            f"{spec.name}: {name} = {std:g} has a mean error of {mean:.3g}")
        others = np.delete(residual, channel, axis=1)
        assert np.all(others == 0.0), (
            f"{spec.name}: {name} alone perturbs the other channels too (by up to "
            f"{np.abs(others).max():.3g})")


def _declares_mass(spec: PlantSpec) -> bool:
    return any(p.key == "mass_scale" for p in spec.supported_perturbations().values())


def _acceleration_mps2(spec: PlantSpec, **fields) -> float:
    """Mean acceleration over 1 s on a straight at 30 % throttle from 15 m/s (after 0.2 s)."""
    plant = _build(spec, **fields)
    plant.reset(PlanarState(speed_mps=15.0))
    n = _steps_per_sample(plant)
    plant.apply(0.0, 30.0)
    plant.step(20 * n)
    v0 = plant.speed_mps()
    plant.step(100 * n)
    return (plant.speed_mps() - v0) / (100 * n * plant.timestep_s)


@contract_check(_declares_mass, "the perturbation mass or payload_kg")
def mass_slows_the_acceleration(spec: PlantSpec) -> None:
    """With mass_scale = 1.2 the car accelerates at most HEAVIER_ACCELERATION_MAX_SHARE of
    the nominal car's acceleration, and still forward."""
    nominal = _acceleration_mps2(spec)
    heavier = _acceleration_mps2(spec, mass_scale=1.2)
    assert nominal > 0.0, (f"{spec.name}: at 30 % throttle on a straight the car does not "
                           f"accelerate ({nominal:.3f} m/s^2)")
    assert 0.0 < heavier < HEAVIER_ACCELERATION_MAX_SHARE * nominal, (
        f"{spec.name}: with mass_scale = 1.2 the car accelerates at {heavier:.3f} m/s^2, "
        f"the nominal car at {nominal:.3f} m/s^2 (expected about 1/1.2 of it)")


def _has_friction_step(spec: PlantSpec) -> bool:
    return spec.capabilities.friction_step


@contract_check(_has_friction_step, "the capability friction_step")
def friction_step_changes_the_road_at_its_time(spec: PlantSpec) -> None:
    """friction_step_time_s = 1 s, friction_step_scale = 0.7: the run equals the nominal
    one before 1 s; after it the motion and (with wheel_data) the tyre side forces
    differ by more than EFFECT_MIN (resp. 10 N); a second run after reset is the same."""
    wheels = spec.capabilities.wheel_data
    nominal = _slalom(spec, _build(spec), wheels=wheels)
    time_s, scale = FRICTION_STEP_FIELDS
    plant = _build(spec, **{time_s: _STEP_TIME_S, scale: _STEP_SCALE})
    stepped = _slalom(spec, plant, wheels=wheels, may_stop=True)
    # sample k is taken after the steps of sample k, so the step's sample is the first
    # whose state differs; the sample before it ends exactly at 1 s
    k = int(round(_STEP_TIME_S / 0.01))
    assert len(stepped.truth) >= k, (
        f"{spec.name}: with a friction step at {_STEP_TIME_S:g} s the plant stopped before "
        f"it: {stepped.stopped}")
    before = np.abs(stepped.both[:k] - nominal.both[:k]).max()
    assert before == 0.0, (f"{spec.name}: the friction step at {_STEP_TIME_S:g} s changed "
                           f"the run before it (by {before:.3g})")
    if stepped.stopped is None:  # else the car left the plant's model: the road changed
        after = float(np.abs(stepped.truth[k:] - nominal.truth[k:]).max())
        assert after > EFFECT_MIN, (
            f"{spec.name}: friction_step_scale = {_STEP_SCALE:g} at {_STEP_TIME_S:g} s "
            f"moves [V, beta, r] by {after:.2g} only after the step")
    if wheels:
        m = min(len(stepped.forces), len(nominal.forces))
        force = float(np.abs(stepped.forces[k:m] - nominal.forces[k:m]).max())
        assert force > 10.0, (f"{spec.name}: the friction step changes the tyre side "
                              f"forces by {force:.2g} N only")
    again = _slalom(spec, plant, wheels=wheels, may_stop=True)
    assert again.same_as(stepped), (
        f"{spec.name}: after reset the friction step run differs from the first one "
        "(reset must restore the road and arm the step again)")


@contract_check()
def non_finite_command_raises_state_error(spec: PlantSpec) -> None:
    """A NaN or infinite command raises StateError in apply() or the next step(); the
    plant can be reset and used again."""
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


def _has_wheel_data(spec: PlantSpec) -> bool:
    return spec.capabilities.wheel_data


@contract_check(_has_wheel_data, "the capability wheel_data")
def wheel_data_follow_the_conventions(spec: PlantSpec) -> None:
    """WheelData's shapes and signs: in a steady left turn the front tyres push left
    (slip angle and side force > 0) and no load is negative; at full throttle from
    5 m/s the driven rear wheels spin faster than the road (slip ratio > 0.01 and
    above the front's; all-NaN slip ratios mean the plant has no wheel speeds)."""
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
    assert len(w.axles) == k and set(w.axles) == {"front", "rear"}, (
        f"{spec.name}: wheel axles {w.axles}")
    assert w.axle_sum("lateral_force_n", "front") > 0.0, (
        f"{spec.name}: front side force {w.axle_sum('lateral_force_n', 'front'):.0f} N in "
        "a left turn (left is +)")
    assert w.axle_mean("slip_angle_rad", "front") > 0.0, (
        f"{spec.name}: front slip angle in a left turn is not > 0")
    assert (np.asarray(w.normal_load_n) >= 0.0).all(), f"{spec.name}: negative tyre load"

    plant.reset(PlanarState(speed_mps=5.0))
    for _ in range(50):  # 0.5 s of full throttle on a straight
        plant.apply(0.0, 100.0)
        plant.step(n)
    slip = np.asarray(plant.wheel_data().slip_ratio, dtype=float)
    if np.isnan(slip).all():
        return
    axles = np.array(w.axles)
    rear, front = slip[axles == "rear"].mean(), slip[axles == "front"].mean()
    assert rear > 0.01 and rear > front, (
        f"{spec.name}: at full throttle the rear slip ratio is {rear:.3g} (front "
        f"{front:.3g}); the convention is (omega r_e - v_x) / max(|v_x|, 0.5 m/s), > 0 "
        "when the driven wheel spins faster than the road")


CHECKS = (
    reset_sets_the_planar_state,
    step_advances_time_by_whole_steps,
    same_seed_same_run_and_noise_only_in_the_measurement,
    every_declared_perturbation_has_an_effect,
    latency_delays_the_measurement,
    each_noise_perturbs_its_own_channel,
    mass_slows_the_acceleration,
    friction_step_changes_the_road_at_its_time,
    non_finite_command_raises_state_error,
    wheel_data_follow_the_conventions,
)


# --- running them -------------------------------------------------------------------------

def _spec(plant: PlantSpec | str) -> PlantSpec:
    return plant if isinstance(plant, PlantSpec) else get_plant_spec(plant)


def applies(check, plant: PlantSpec | str) -> bool:
    """Whether a check applies to the plant (what it checks is declared)."""
    return check.applies(_spec(plant))


def check_plant(plant: PlantSpec | str) -> list[str]:
    """Run every check that applies to the plant (a PlantSpec or a registered name).
    Returns the names of the checks that ran; raises AssertionError listing every
    failed one, one line each."""
    spec = _spec(plant)
    ran, failed = [], []
    for check in CHECKS:
        if not check.applies(spec):
            continue
        ran.append(check.__name__)
        try:
            check(spec)
        except AssertionError as exc:
            failed.append(f"{check.__name__}: {exc}")
    if failed:
        raise AssertionError(f"{spec.name} fails {len(failed)} of {len(ran)} contract "
                             "checks:\n" + "\n".join(failed))
    return ran


def contract_tests(plant: PlantSpec | str):
    """A pytest test function running every check on the plant (a PlantSpec or a
    registered name), one case per check; a check that does not apply is skipped with
    what it needs. Assign it to a test_ name in a test module:

        test_my_car_keeps_the_plant_contract = contract_tests("my-car")
    """
    import pytest  # only the plug-in author's tests need it

    @pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
    def test_plant_keeps_the_contract(check, tmp_path, monkeypatch):
        monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
        spec = _spec(plant)
        if not check.applies(spec):
            pytest.skip(f"{spec.name} does not declare {check.needs}")
        check(spec)

    return test_plant_keeps_the_contract


def main(argv: list[str] | None = None) -> int:
    """`python -m drift_testbed.plants.contract NAME ...`: each check's result per plant;
    exit 0 if all pass, 1 if any fails, 2 for an unknown plant."""
    names = sys.argv[1:] if argv is None else argv
    if not names:
        print("usage: python -m drift_testbed.plants.contract PLANT [PLANT ...]",
              file=sys.stderr)
        return 2
    code = 0
    for name in names:
        try:
            spec = get_plant_spec(name)
        except ConfigError as exc:
            print(f"contract: error: {exc}", file=sys.stderr)
            return 2
        for check in CHECKS:
            if not check.applies(spec):
                print(f"{name}: {check.__name__}: skipped (does not declare {check.needs})")
                continue
            try:
                check(spec)
            except AssertionError as exc:
                code = 1
                print(f"{name}: {check.__name__}: FAILED: {exc}")
            else:
                print(f"{name}: {check.__name__}: ok")
    return code


if __name__ == "__main__":
    sys.exit(main())
