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
