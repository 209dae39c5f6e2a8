"""The loop's fused accessor and the controller's float paths give what the slow ones gave
(round 4 of docs/performance.md; speed itself is measured in benchmarks/)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from controller.compiled import BufferedFunction
from controller.equilibrium import EquilibriumSolver, newton_steps
from controller.errors import StateError
from controller.nmpc import NmpcSettings, RtiNmpc
from drift_testbed.plants import make_plant
from drift_testbed.plants.api import PlanarState, Plant
from drift_testbed.plants.commonroad import CommonRoadPlantParams
from drift_testbed.plants.mujoco.plant import SNAPSHOT_ROWS, MujocoPlant
from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load
from drift_testbed.sim.observer import RunObserver


def _bits(values) -> list[bytes]:
    """Each value's float64 bits (so -0.0 != 0.0 and NaN == NaN of the same payload)."""
    return [struct.pack("<d", float(v)) for v in values]


class _CompareTruth(RunObserver):
    """At every sample: the plant's logged_truth against Plant's default, which asks the
    accessors one by one."""

    def __init__(self):
        self.samples = 0

    def on_step(self, row, plant, control) -> None:
        assert _bits(plant.logged_truth()) == _bits(Plant.logged_truth(plant))
        self.samples += 1


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["mujoco", "double-track", "commonroad", "single-track"])
def test_each_plants_logged_truth_is_its_accessors_bit_for_bit(plant):
    """Over the approach, the activation and the drift's start (the sideslip grows past
    0.2 rad on every plant by 8.5 s: CommonRoad's lagging rear lets go last, at ~7.2 s),
    with the plant's default sensor noise."""
    check = _CompareTruth()
    result = run_drift(load("paper-drift", ["duration_s=8.5"], plant=plant), observer=check)
    assert check.samples == 850
    assert result.metrics["activated_at_s"] is not None
    assert result.metrics["max_abs_sideslip_rad"] > 0.2


def test_a_subclass_that_redefines_an_accessor_is_logged_by_it():
    """A plug-in built on a plant with a fused logged_truth keeps its own accessor in the
    log: it gets the default, which asks the accessors."""

    class Turned(MujocoPlant):
        def heading_rad(self) -> float:
            return 1.25

    class Plain(MujocoPlant):
        pass

    assert Turned.logged_truth is Plant.logged_truth
    assert Plain.logged_truth is MujocoPlant.logged_truth
    sc = load("paper-drift", ["duration_s=0.5"], plant="mujoco")
    got = {}
    run_drift(sc, setup=lambda p, c: got.update(p=p))
    plant = got["p"]
    plant.__class__ = Turned
    assert plant.logged_truth()[2] == 1.25


def _screen_reference(solver: EquilibriumSolver, guesses: np.ndarray, sp: np.ndarray):
    """EquilibriumSolver._screen as main had it: the map called on numpy arrays (CasADi's
    conversions) instead of on buffers (the steps from the same newton_steps)."""
    n = len(guesses)
    res_map = solver._res.map(n)
    z = guesses.T.copy()
    step_cap = np.array([[2.0], [0.5], [5e3]])
    for _ in range(40):
        r, j = (np.asarray(v) for v in res_map(z, sp))
        jac = j.reshape(3, n, 3).transpose(1, 0, 2)
        dz = newton_steps(jac, r.T).T
        z = z - np.clip(np.nan_to_num(dz, nan=0.0), -step_cap, step_cap)
    r = np.asarray(res_map(z, sp)[0])
    return z, r


@pytest.mark.parametrize("compiled", [False, True])
def test_the_equilibrium_screen_on_buffers_is_the_map_call_bit_for_bit(compiled):
    """The 40 Newton sweeps over the 315 guesses (CasADi's virtual machine on buffers, or
    the compiled map), end points and residuals, at a drift point, straight driving (a
    root at zero), a fast small-slip point and a large-slip one, against main's map call;
    then the whole search's equilibria are the reference solver's."""
    solver = EquilibriumSolver(compiled=compiled)
    reference = EquilibriumSolver()
    rng = np.random.default_rng(3)
    for v, beta in ((5.0, -0.3), (8.0, 0.0), (20.0, 0.05), (3.0, 0.6)):
        guesses = np.column_stack([rng.uniform(-2, 2, 315), rng.uniform(-0.7, 0.7, 315),
                                   rng.uniform(-3e3, 3e3, 315)])
        sp = np.array([v, beta])
        z_ref, r_ref = _screen_reference(solver, guesses, sp)
        picked = solver._screen(guesses, sp)
        r_fast = solver._res_map[2][0].reshape(3, 315, order="F")  # the last sweep's
        assert r_fast.tobytes() == r_ref.tobytes()
        near = np.isfinite(r_ref).all(0) & (np.max(np.abs(r_ref), 0) < 1e-4)
        assert len(picked) >= 1 and all(
            any(p.tobytes() == q.tobytes() for q in z_ref.T[near]) for p in picked)
        assert solver.solve(v, beta) == reference.solve(v, beta)
    if compiled:  # the C ran (a machine without a compiler would test the fallback twice)
        assert not isinstance(solver._res_map[0], BufferedFunction)


def test_the_nmpc_reference_in_floats_takes_and_refuses_what_numpy_did():
    nmpc = RtiNmpc(NmpcSettings(jit=False))
    nmpc.set_reference(np.float64(5.5), -0.25)
    assert nmpc._ref.tolist() == [5.5, -0.25]
    for bad in ((np.nan, 0.1), (5.0, np.inf), (-np.inf, 0.0)):
        with pytest.raises(StateError, match="NMPC reference is not finite"):
            nmpc.set_reference(*bad)
    assert nmpc._ref.tolist() == [5.5, -0.25]


def test_the_nmpc_sample_times_are_a_fresh_copy_of_the_grid():
    s = NmpcSettings(jit=False)
    nmpc = RtiNmpc(s)
    times = nmpc.predicted_times_s
    assert times.tobytes() == (np.arange(s.horizon_steps + 1) * s.sample_time_s).tobytes()
    times[:] = -1.0  # a consumer's own array
    assert nmpc.predicted_times_s[1] == s.sample_time_s


def test_the_delayed_sensors_truth_rows_in_c_are_the_python_rows_bit_for_bit():
    """The compiled snapshot rows' [V, beta, r] against _truth_rows: a drifting run's
    states (latency on, so the rows are what the plant recorded) and hostile rows (the
    car at rest: zero velocities of both signs; backwards; a tiny or a spinning state)."""
    sc = load("paper-drift", ["duration_s=7", "plant.latency_s=0.02"], plant="mujoco")
    seen = []

    class Keep(RunObserver):
        def on_step(self, row, plant, control):
            seen.append(plant._snapshots[:10].copy())

    got = {}
    run_drift(sc, observer=Keep(), setup=lambda p, c: got.update(p=p))
    plant = got["p"]
    assert plant._compiled is not None and plant._sensor.delayed
    rng = np.random.default_rng(5)
    hostile = np.zeros((8, 10))
    hostile[:, :4] = rng.normal(size=(8, 4))
    hostile[:, :4] /= np.linalg.norm(hostile[:, :4], axis=1, keepdims=True)
    hostile[0, :4] = [1.0, 0.0, 0.0, 0.0]
    hostile[1, 4:] = -0.0
    hostile[2, 4:7] = [-3.0, 0.5, 0.0]
    hostile[3, 4:] = 1e-300
    hostile[4, 4:] = rng.normal(size=6) * 40.0
    hostile[5, 4:] = [0.0, -0.0, 0.0, 0.0, 0.0, 1e-20]
    for rows in [*seen[::7], hostile]:
        plant._snapshots[: len(rows)] = rows
        fast = plant._snapshot_truth(len(rows)).copy()
        ref = plant._truth_rows(plant._snapshots[: len(rows)])
        assert fast.tobytes() == ref.tobytes()
    assert len(seen) == 700 and SNAPSHOT_ROWS >= 10


def test_the_commonroad_model_on_python_floats_is_its_numpy_scalar_run():
    """The package's model on a state and input of Python floats gives the bits it gave on
    numpy scalars (what the motor map's output made them): a slalom at full throttle
    into a slide, a friction step at 1.5 s, to the spin at 2.34 s, where both stop at the
    same step."""

    params = CommonRoadPlantParams(friction_step_time_s=1.5, friction_step_scale=0.7)
    plain = make_plant("commonroad", params)
    scalar = make_plant("commonroad", params)
    scalar._torque_scale = np.float64(scalar._torque_scale)  # the torque a numpy scalar
    start = PlanarState(speed_mps=9.0, sideslip_rad=0.05, yaw_rate_radps=0.2)
    for plant in (plain, scalar):
        plant.reset(start)
    assert not isinstance(plain._x[3], np.float64)
    stopped = []
    for k in range(600):
        delta = 0.12 * np.sin(0.9 * k * 0.01)
        for plant in (plain, scalar):
            plant.apply(delta, 100.0)
            try:
                plant.step(10)
            except StateError as exc:
                stopped.append((k, str(exc)))
        if stopped:
            break
        scalar._x = [np.float64(v) for v in scalar._x]  # as main's state was
        assert _bits(plain._x) == _bits(scalar._x), k
    assert len(stopped) == 2 and stopped[0] == stopped[1] and stopped[0][0] > 200
    assert plain.p is plain._package_params[1]  # the friction step happened


def _substeps_reference(plant, x) -> int:
    """CommonRoadPlant._substeps as main wrote it (every term from the parameters)."""
    from drift_testbed.plants import commonroad as cr

    p = plant.p
    v = max(x[3], cr.PACKAGE_MIN_SPEED_MPS)
    u_w = max(v * abs(math.cos(x[6])) * math.cos(x[2]) - 0.5 * abs(x[5]) * p.a,
              cr.PACKAGE_MIN_SPEED_MPS)
    weight = p.m * cr.GRAVITY_MPS2
    fz_max = weight * max(p.a, p.b) / (p.a + p.b) + p.m * abs(plant._accel_input) * p.h_s / (
        p.a + p.b)
    lam_wheel = p.R_w ** 2 * plant._kx_per_fz * fz_max / (p.I_y_w * u_w)
    c_sum = plant._ky_per_fz * weight
    lam = max(lam_wheel, c_sum / (p.m * v), c_sum * max(p.a, p.b) ** 2 / (p.I_z * v))
    return min(cr.MAX_SUBSTEPS, max(1, math.ceil(lam * plant.timestep_s / cr.RK4_STABLE_LAMBDA_H)))


def test_the_commonroad_substep_count_from_its_cached_terms_is_the_formulas():
    """Over random states and accelerations (standstill to 40 m/s, wheel speeds near zero,
    where the count grows), before and after a friction step (another parameter object)."""
    params = CommonRoadPlantParams(friction_step_time_s=0.01, friction_step_scale=0.5)
    plant = make_plant("commonroad", params)
    plant.reset(PlanarState(speed_mps=5.0))
    rng = np.random.default_rng(8)
    counts = set()
    for phase in range(2):
        if phase:
            plant.step(20)
            plant.step(1)  # its first step after the friction step: the other parameters
            assert plant.p is plant._package_params[1]
        for _ in range(3000):
            x = [0.0, 0.0, rng.uniform(-0.6, 0.6), rng.uniform(0.0, 40.0) ** rng.uniform(0.2, 1),
                 0.0, rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), 0.0, 0.0]
            plant._accel_input = rng.normal() * 10.0
            counts.add(plant._substeps(x))
            assert plant._substeps(x) == _substeps_reference(plant, x)
    assert len(counts) > 3
