"""Fast evaluations give what the slow ones gave (speed itself is measured in benchmarks/)."""

from __future__ import annotations

import math

import numpy as np

from controller.supervisor import Supervisor, activation_threshold_function


def test_activation_threshold_on_buffers_is_the_function_call():
    sup = Supervisor()
    f = activation_threshold_function(sup.vehicle, sup.settings.activation_lambda)
    rng = np.random.default_rng(0)
    for v, beta, tau in zip(rng.uniform(1, 40, 500), rng.uniform(-1.5, 1.5, 500),
                            rng.uniform(-100, 100, 500), strict=True):
        assert sup.activation_threshold(v, beta, tau) == float(f(v, beta, tau))


def test_bench_decomposition_accounts_for_the_loop_and_leaves_the_run_unchanged():
    """The decomposition's parts are the run's (no timing asserted): they are
    non-negative, the plant and controller parts fit in the loop's wall time, and the
    instrumented run gives the same trajectory as a plain one."""
    from drift_testbed.bench.closed_loop import bench_closed_loop
    from drift_testbed.runs.drift import run_drift
    from drift_testbed.scenario import load

    r = bench_closed_loop("double-track", duration_s=5.5, figures=True)  # figures: `bench` does
    assert r["figures_s"] > 0
    assert r["termination"] == "completed" and r["nmpc_solves"] > 0
    parts = ("physics_s", "plant_python_s", "nmpc_compiled_s", "controller_python_s",
             "archive_wheel_data_s", "loop_glue_s", "outputs_s")
    assert all(r[k] >= 0 for k in parts), r
    inside = sum(r[k] for k in parts[:6])
    # the parts add up to the loop (each less what its timers cost; the loop glue is the
    # remainder, 0 if the timers' calibration took off a little too much)
    assert abs(inside - r["closed_loop_s"]) < 1e-6 * max(1.0, r["closed_loop_s"]) or (
        r["loop_glue_s"] == 0.0 and inside > r["closed_loop_s"])
    assert 0 < r["timer_in_window_us"] and 0 < r["timer_outside_window_us"]
    assert r["closed_loop_s"] <= r["closed_loop_timed_s"]
    assert r["closed_loop_over_parts"] >= 1.0
    plain = run_drift(load("paper-drift", ["duration_s=5.5"], plant="double-track"))
    for key in ("sim_duration_s", "activated_at_s", "max_abs_sideslip_rad"):
        assert r[key.replace("sim_duration_s", "sim_s")] == plain.metrics[key]


def test_the_drivers_interpolation_is_numpys_bit_for_bit():
    from drift_testbed.drivers.scripted import interp_scalar

    rng = np.random.default_rng(4)
    for trial in range(400):
        n = int(rng.integers(1, 9))
        # knots on a coarse grid: repeated times (steps in a table) are common
        xp = np.sort(np.round(rng.uniform(-3.0, 3.0, n), int(rng.integers(0, 3))))
        fp = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 3)
        if trial % 7 == 0:
            fp[int(rng.integers(0, n))] = np.inf  # numpy's NaN branches
        xs = np.concatenate([rng.uniform(-4.0, 4.0, 20), xp, np.nextafter(xp, 9.0),
                             np.nextafter(xp, -9.0), [np.nan]])
        for x in xs.tolist():
            want, got = float(np.interp(x, xp, fp)), interp_scalar(x, xp.tolist(), fp.tolist())
            assert np.array(want).tobytes() == np.array(got).tobytes(), (x, xp, fp)


def test_write_sample_stores_what_append_stores_and_reads_back_by_name():
    from drift_testbed.sim.recorder import Recorder

    cols = ["t", "a", "b", "c", "d"]
    values = [
        ((0.0, 1.5), {"c": 2.0, "b": -0.0}),
        ((1.0, np.float32(0.1)), {"d": np.int64(7), "c": True}),
        ((2.0, None), {"b": "3.25"}),  # what the memoryview refuses: numpy's conversion
        ((3.0, 4.0), {"a": 5.0}),  # a log column that is also a leading one: log's value
    ]
    fast, slow = Recorder(cols, 1), Recorder(cols, 1)  # both grow
    rows = []
    for lead, log in values:
        rows.append(fast.write_sample(lead, log))
        slow.append({**dict(zip(cols, lead, strict=False)), **log})
    assert fast.rows == slow.rows == 4
    assert fast._data[:4].tobytes() == slow._data[:4].tobytes()
    assert rows[0]["c"] == 2.0 and np.isnan(rows[0]["d"]) and rows[3]["a"] == 5.0
    assert list(rows[1]) == cols
    assert np.array(list(rows[1].values())).tobytes() == fast._data[1].tobytes()
    assert rows[0].get("no such column") is None and "b" in rows[2] and len(rows[2]) == 5
    assert rows[2]["b"] == 3.25  # kept after the recorder grew past it


def _wheel_reference(plant, d) -> dict:
    """The MuJoCo plant's wheel data per wheel and per contact with numpy (its formula
    before the Python-float version), on data d after mj_forward."""
    import mujoco

    m, res = plant.model, np.zeros(6)
    kappa, alpha, heading = np.zeros(4), np.zeros(4), np.zeros((4, 2))
    for k in range(4):
        x_axis = d.site_xmat[plant._hub_site[k]].reshape(3, 3)[:2, 0]
        heading[k] = x_axis / np.linalg.norm(x_axis)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, plant._hub_site[k], res, 0)
        hx, hy = heading[k]
        vx, vy = res[3] * hx + res[4] * hy, -res[3] * hy + res[4] * hx
        spin = d.qvel[plant._spin_dof[k]] * plant.rolling_radius_m[k]
        kappa[k] = (spin - vx) / max(abs(vx), 0.5)
        alpha[k] = -math.atan2(vy, abs(vx))
    world, f6 = np.zeros((4, 3)), np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        for side in (0, 1):
            k = plant._geom_tyre.get(int(con.geom[side]))
            if k is not None:
                mujoco.mj_contactForce(m, d, i, f6)
                w = con.frame.reshape(3, 3).T @ f6[:3]
                world[k] += np.eye(3).T @ (w if side == 1 else -w)
    hx, hy = heading[:, 0], heading[:, 1]
    return {"slip_ratio": kappa, "slip_angle_rad": alpha, "normal_load_n": world[:, 2],
            "longitudinal_force_n": hx * world[:, 0] + hy * world[:, 1],
            "lateral_force_n": -hy * world[:, 0] + hx * world[:, 1]}


def test_the_mujoco_plants_float_accessors_are_its_numpy_formulas_bit_for_bit():
    """The kinematics (measure, speed, sideslip) and the wheel data in Python floats give
    the numpy formulas' bits, over a run that drifts and spins the rear wheels."""
    from drift_testbed.plants.api import PlanarState
    from drift_testbed.plants.mujoco.plant import MujocoPlant

    p = MujocoPlant()
    p.reset(PlanarState(speed_mps=15.0))
    for k in range(250):
        p.apply(0.3 * math.sin(0.03 * k), 100.0 if k > 80 else 30.0)
        p.step(10)
        _, v, omega = p._body_velocity()
        _, vx, vy, r = p._kinematics()
        assert (vx, vy, r) == (v[0], v[1], omega[2])
        assert p.speed_mps() == math.hypot(v[0], v[1])
        if k % 10 == 0:
            w = p.wheel_data()  # leaves p._scratch at the state, after mj_forward
            ref = _wheel_reference(p, p._scratch)
            for field, want in ref.items():
                assert np.asarray(getattr(w, field)).tobytes() == want.tobytes(), (k, field)
    assert abs(p.sideslip_rad()) > 0.1  # the run drifted


class _NumpyLateralEstimator:
    """LateralFrictionEstimator's per-sample arithmetic as it was written in numpy (before it
    became floats), on the estimator's own state: the reference of its floats."""

    def __init__(self, est):
        self.est = est

    def update(self, measured):
        from controller.friction import STEADINESS_FILTER_S

        e = self.est
        s, ts = e.settings, e.sample_time_s
        y = np.asarray(measured, dtype=float)
        e.learning = sliding = False
        if e._prev is not None:
            prev = np.asarray(e._prev)
            beta_rate = (y[1] - prev[1]) / ts
            e._beta_rate += min(1.0, ts / STEADINESS_FILTER_S) * (beta_rate - e._beta_rate)
            accel = np.array([(y[0] - prev[0]) / ts, 0.5 * (y[0] + prev[0]) * (
                beta_rate + 0.5 * (y[2] + prev[2]))])
            acc = np.asarray(e._accel)
            acc = acc + min(1.0, ts / s.lateral_floor_smoothing_s) * (accel - acc)
            e._accel = tuple(acc.tolist())
            e.floor = float(np.hypot(*acc)) / (s.lateral_floor_margin * e.vehicle.gravity_mps2)
            sliding = abs(y[1]) >= s.lateral_min_sideslip_rad
        if sliding:
            pred, sens = (float(v) for v in e._predict_function(np.asarray(e._prev), e.mu))
            rate_error, rate_sens = (y[1] - pred) / ts, sens / ts
            smooth = 1.0 if s.lateral_smoothing_s == 0 else min(1.0, ts / s.lateral_smoothing_s)
            if e._sens == 0.0:
                e._error, e._sens = rate_error, rate_sens
            e._error += smooth * (rate_error - e._error)
            e._sens += smooth * (rate_sens - e._sens)
            e.learning = (abs(e._beta_rate) <= s.lateral_max_sideslip_rate_radps
                          and abs(e._sens) * max(y[0], 1.0)
                          >= s.lateral_gate_g * e.vehicle.gravity_mps2)
        if e.learning:
            step = e._error / e._sens
            if step >= 0:
                change = min(step * ts / s.lateral_time_constant_s, s.lateral_max_rate_per_s * ts)
            else:
                change = max(step * ts / s.lateral_fall_time_constant_s,
                             -s.lateral_max_fall_rate_per_s * ts)
            mu = float(np.clip(e.mu + change, s.min_friction, s.max_friction))
            e._error -= e._sens * (mu - e.mu)
            e.mu = mu
        if not sliding:
            e._error = e._sens = 0.0
        e.mu = float(min(max(e.mu, e.floor), s.max_friction))
        return e.theta


def _drift_measurements(n: int, seed: int):
    """[V, beta, r] and held commands of a car going into a slide on the single-track model
    (a road of mu 0.9 under a car at its mu 1.0 equilibrium), with sensor noise: the
    estimator learns, moves and leaves the slide."""
    import casadi as ca

    from controller.equilibrium import drift_equilibrium
    from controller.model import NU
    from controller.ocp import interval_step_function
    from controller.vehicle import VehicleParams

    vp = VehicleParams()
    step = interval_step_function(vp, 1)
    x = eq = np.array(drift_equilibrium(17.0, -0.30, vp).state)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        y = x[:3] + rng.normal(0.0, [0.02, 0.004, 0.01])
        if k >= 3 * n // 4:  # the last quarter measured straight: out of the slide
            y[1] *= 0.1
        out.append((y, x[3] + rng.normal(0.0, 0.01), x[4]))
        x = np.asarray(step(ca.DM(x), ca.DM.zeros(NU), ca.DM([0, 0, 0, 0.9, 0.9, 0]),
                            0.01)).ravel()
        x = x + 0.1 * (eq - x)  # held near the drift (open loop it is unstable) ...
        x[1] += rng.normal(0.0, 0.002)  # ... with a wandering sideslip
    return out


def _bits(value):
    """A float's (or a tuple of floats') exact value, whatever its type; a bool as it is."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    return float(value).hex()


def test_the_lateral_friction_estimate_in_floats_is_its_numpy_formula_bit_for_bit():
    """The estimator's prediction through Function.buffer and its arithmetic in Python
    floats give what the CasADi call and the numpy 2-vectors gave, state by state."""
    from controller.friction import FrictionEstimatorSettings, LateralFrictionEstimator
    from controller.vehicle import VehicleParams

    settings = FrictionEstimatorSettings(friction_adaptation=True, method="lateral")
    fast, slow = (LateralFrictionEstimator(settings, VehicleParams(), 0.01) for _ in "ab")
    reference = _NumpyLateralEstimator(slow)
    learnt = outside = 0
    for y, steer, throttle in _drift_measurements(600, seed=3):
        got, want = fast.update(y), reference.update(y)
        assert np.array(got).tobytes() == want.tobytes()
        assert np.array(got).tobytes() == fast.theta.tobytes()
        for name in ("mu", "floor", "_error", "_sens", "_beta_rate", "_accel", "learning"):
            assert _bits(getattr(fast, name)) == _bits(getattr(slow, name)), name
        learnt += fast.learning
        outside += fast._sens == 0.0  # not sliding
        for est in (fast, slow):
            est.hold(y, steer, throttle)
    assert learnt > 50 and abs(fast.mu - 1.0) > 0.1 and outside > 10  # learnt, moved, left


def test_the_nmpc_friction_check_in_floats_takes_and_refuses_what_numpy_did():
    import pytest

    from controller.errors import StateError
    from controller.nmpc import NmpcSettings, RtiNmpc

    nmpc = RtiNmpc(NmpcSettings())
    nmpc.set_friction(np.float64(0.7), 0.8)
    assert nmpc.friction.tolist() == [0.7, 0.8]
    for bad in ((0.0, 1.0), (1.0, -0.5), (np.nan, 1.0), (1.0, np.inf)):
        with pytest.raises(StateError, match="friction must be finite and > 0"):
            nmpc.set_friction(*bad)
    assert nmpc.friction.tolist() == [0.7, 0.8]


def test_the_command_integrator_in_floats_is_its_numpy_formula_bit_for_bit():
    """np.clip(value + dt rates, lo, hi) on the 2-vector, against the floats: random rates
    that run into both bounds, ties at the bounds and signed zeros."""
    from controller.floats import clip
    from controller.nmpc import NmpcSettings
    from drift_testbed.controllers.integrator import CommandIntegrator

    s = NmpcSettings()
    lo = np.array([-s.max_steer_wheel_rad, s.min_terminal_throttle_pct])
    hi = np.array([s.max_steer_wheel_rad, s.max_throttle_pct])
    cmds, value = CommandIntegrator(s, 0.0, 0.0), np.array([0.0, 0.0])
    rng = np.random.default_rng(5)
    for k in range(3000):
        rates = rng.normal(0.0, [5.0, 500.0]) * (k % 5 != 0)
        if k % 97 == 0:
            rates = -value / 0.005  # lands on zero (and sometimes on -0.0)
        dt = 0.005
        value = np.clip(value + dt * rates, lo, hi)
        held_want = value.copy()
        value = np.clip(value + dt * rates, lo, hi)
        held = cmds.hold_mid_sample(rates, 2 * dt)
        assert np.array(held).tobytes() == held_want.tobytes()
        assert cmds.value.tobytes() == value.tobytes()
    vals = [-0.0, 0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 0.5]
    for x in vals:
        for a in vals[:4] + vals[5:]:
            for b in vals[:4] + vals[5:]:
                assert np.array(clip(x, a, b)).tobytes() == np.array(np.clip(x, a, b)).tobytes()


def test_the_logged_equilibrium_newton_lands_on_scipys_root():
    """The drift equilibrium's Newton on buffers (the logged yaw_rate_eq_radps) and the
    exact solve of track() against scipy's root (MINPACK's hybrid method, the solver
    before) from the same guess, along a reference that moves as the supervisor's ramps
    do: the same root, r (what is logged) to 1e-12 rad/s (measured: up to 2.2e-13),
    delta and F_xr to 1e-11 relative (scipy's own step tolerance leaves ~1e-12)."""
    from scipy.optimize import root

    from controller.equilibrium import EquilibriumSolver, pick_drift

    solver = EquilibriumSolver()
    eq = pick_drift(solver.solve(17.0, -0.30), -0.30)
    z, speed, sideslip = None, 17.0, -0.30
    rng = np.random.default_rng(2)
    for _ in range(150):
        guess = np.array([eq.yaw_rate_radps, eq.road_wheel_angle_rad, eq.rear_force_n])
        sp = np.array([speed, sideslip])

        def fun(w, sp=sp):
            r, j = solver._res(w, sp)
            return np.array(r).ravel(), np.array(j)

        want = root(fun, guess, jac=True, method="hybr").x
        z = solver.track_root(speed, sideslip, z)
        eq = solver.track(speed, sideslip, eq)
        got = np.array([eq.yaw_rate_radps, eq.road_wheel_angle_rad, eq.rear_force_n])
        for w in (z, got):
            assert abs(w[0] - want[0]) <= 1e-12, (w, want)
            assert np.all(np.abs(w - want) <= 1e-11 * np.maximum(np.abs(want), 1.0)), (w, want)
        speed += rng.uniform(-0.06, 0.06)
        sideslip += rng.uniform(-0.006, 0.006)
    assert solver.track_root(17.0, -1.5, None) is None  # no drift equilibrium there


def test_single_track_plant_on_buffers_steps_as_the_function_call():
    """The single-track plant's buffered RK4 step and axle forces are its CasADi
    Functions called on numbers, bit for bit, through a friction step and with the
    delayed sensor (which keeps past states)."""
    from drift_testbed.plants.api import PlanarState
    from drift_testbed.plants.single_track import (
        SingleTrackPlant,
        SingleTrackPlantParams,
        _axle_force_function,
        _pose_step_function,
    )

    params = SingleTrackPlantParams(latency_s=0.02, friction_step_time_s=0.3,
                                    friction_step_scale=0.7)
    plant = SingleTrackPlant(params)
    plant.reset(PlanarState(speed_mps=15.0, sideslip_rad=-0.1, yaw_rate_radps=0.3))
    models = [(_pose_step_function(rear, plant.timestep_s, front),
               _axle_force_function(front, rear))
              for front, rear, _, _ in plant._models]
    s = np.array([15.0, -0.1, 0.3, 0.0, 0.0, 0.0])
    history = []
    rng = np.random.default_rng(1)
    for k in range(60):  # 0.6 s of 10-step samples: the friction step at 0.3 s
        cmd = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0, 100)])
        plant.apply(*cmd)
        step, forces = models[1 if k * 0.01 >= 0.3 - 1e-12 else 0]
        for _ in range(10):
            s = np.asarray(step(s, cmd)).ravel()
            history.append(s[:3])
        plant.step(10)
        assert plant.logged_truth() == (s[3], s[4], s[5], cmd[0], s[0], s[1])
        expected = np.asarray(forces([*s[:3], *cmd])).ravel()
        wheels = plant.wheel_data()
        assert wheels.lateral_force_n.tolist() == expected[:2].tolist()
        assert wheels.slip_angle_rad.tolist() == expected[3:5].tolist()
        assert wheels.normal_load_n[1] == expected[5]
        if len(history) > 20:  # 20 ms latency: the state of 20 steps ago
            np.testing.assert_array_equal(plant.measure(), history[-21])
