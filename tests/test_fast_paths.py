"""Fast evaluations give what the slow ones gave (speed itself is measured in benchmarks/)."""

from __future__ import annotations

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

    r = bench_closed_loop("double-track", duration_s=5.5, figures=False)
    assert r["termination"] == "completed" and r["nmpc_solves"] > 0
    parts = ("physics_s", "plant_python_s", "nmpc_compiled_s", "controller_python_s",
             "archive_wheel_data_s", "loop_glue_s", "outputs_s")
    assert all(r[k] >= 0 for k in parts), r
    inside = sum(r[k] for k in parts[:6])
    assert abs(inside - r["closed_loop_s"]) < 1e-6 * max(1.0, r["closed_loop_s"])
    assert r["closed_loop_over_parts"] >= 1.0
    plain = run_drift(load("paper-drift", ["duration_s=5.5"], plant="double-track"))
    for key in ("sim_duration_s", "activated_at_s", "max_abs_sideslip_rad"):
        assert r[key.replace("sim_duration_s", "sim_s")] == plain.metrics[key]
