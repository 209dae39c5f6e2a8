"""The compiled RTI sample against the interpreted one, and the no-compiler fallback."""

import numpy as np
import pytest

from controller import compiled
from controller.nmpc import NmpcSettings, RtiNmpc
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.single_track import SingleTrackPlant

REF = (20.0, -0.43)
# the offset-free observer on, so that its update inside the compiled sample is covered too
OBSERVER = dict(disturbance_observer=True, disturbance_filter_time_s=0.5)


def lockstep(settings: NmpcSettings, seconds: float, x0=(15.0, 0.0, 0.0, 0.0, 0.0)):
    """Closed loop on the compiled controller; the interpreted one gets the same states.
    Returns the largest |u0 difference| of each step and both controllers."""
    fast = RtiNmpc(settings)
    slow = RtiNmpc(NmpcSettings(**{**settings.__dict__, "jit": False}))
    assert fast.library is not None and slow.library is None
    vp = fast.vehicle
    plant = SingleTrackPlant(vehicle=vp)
    plant.reset(PlanarState(x0[0], x0[1], x0[2], road_wheel_angle_rad=vp.steering_ratio * x0[3]))
    cmds = CommandIntegrator(settings, x0[3], x0[4])
    x = np.concatenate([plant.measure(), cmds.value])
    fast.reset(x, REF)
    slow.reset(x, REF)
    diffs, infos = [], []
    for _ in range(int(seconds / settings.sample_time_s)):
        x = np.concatenate([plant.measure(), cmds.value])
        u, info = fast.step(x)
        u_slow, info_slow = slow.step(x)
        diffs.append(float(np.abs(u - u_slow).max()))
        infos.append((info, info_slow))
        for _ in range(10):
            cmds.integrate(u, plant.timestep_s)
            plant.apply(vp.steering_ratio * cmds.steer_wheel_rad, cmds.throttle_pct)
            plant.step()
    return np.array(diffs), infos, fast, slow


def test_compiled_and_interpreted_agree_step_by_step():
    diffs, infos, fast, slow = lockstep(NmpcSettings(**OBSERVER), 3.0)
    assert diffs.max() <= 1e-6  # the required bound on u0 over a closed-loop run
    assert all(a.success and b.success for a, b in infos)
    assert [a.qp_iterations for a, _ in infos] == [b.qp_iterations for _, b in infos]
    np.testing.assert_allclose(fast.predicted_states, slow.predicted_states, atol=1e-6)
    np.testing.assert_allclose(fast.disturbance, slow.disturbance, atol=1e-9)
    assert np.any(fast.disturbance != 0.0)  # the observer did run


def test_failed_qp_is_handled_the_same_on_both_paths():
    # one HPIPM iteration cannot solve the first QP from a zero-rate guess: both fall back
    settings = NmpcSettings(qp_max_iterations=1, shooting_intervals=10, **OBSERVER)
    diffs, infos, fast, slow = lockstep(settings, 0.1)
    assert not infos[0][0].success and infos[0][0].fallback
    assert [a.success for a, _ in infos] == [b.success for _, b in infos]
    assert [a.qp_status for a, _ in infos] == [b.qp_status for _, b in infos]
    assert fast.failures == slow.failures > 0
    assert diffs.max() <= 1e-6
    assert np.all(np.isfinite(fast.predicted_states))


def test_compiled_library_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIFT_TESTBED_CACHE", str(tmp_path))
    settings = NmpcSettings(shooting_intervals=4, horizon_steps=8)
    first = RtiNmpc(settings).library.path
    assert first.parent == tmp_path and first.exists()
    mtime = first.stat().st_mtime_ns
    assert RtiNmpc(settings).library.path == first
    assert first.stat().st_mtime_ns == mtime  # loaded, not rebuilt


def test_no_compiler_warns_once_and_runs_interpreted(monkeypatch):
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    monkeypatch.setattr(compiled, "_warned", False)
    settings = NmpcSettings(shooting_intervals=4, horizon_steps=8)
    with pytest.warns(RuntimeWarning, match="no C compiler") as record:
        first = RtiNmpc(settings)
        RtiNmpc(settings)
    assert len(record) == 1
    assert first.library is None
    first.reset(np.array([15.0, 0.0, 0.0, 0.0, 0.0]), REF)
    u, info = first.step(np.array([15.0, 0.0, 0.0, 0.0, 0.0]))
    assert info.success and info.compiled_ms == 0.0 and info.preparation_ms > 0
    assert u.shape == (2,)


def test_split_phases_give_the_same_sample_as_step():
    # observe / prepare / feedback / shift (always interpreted) on one controller, step
    # (compiled) on another: the public split API stays a faithful RTI, observer included
    settings = NmpcSettings()
    whole, split = RtiNmpc(settings), RtiNmpc(settings)
    x = np.array([15.0, 0.0, 0.0, 0.0, 0.0])
    whole.reset(x, REF)
    split.reset(x, REF)
    for k in range(30):
        x = whole.predicted_states[1] + 1e-3 * np.sin(k + np.arange(5))
        u, _ = whole.step(x)
        split.observe(x)
        split.prepare()
        u_split, info = split.feedback(x)
        split.shift()
        assert info.success
        np.testing.assert_allclose(u_split, u, atol=1e-6)


@pytest.mark.parametrize("jit", [True, False])
def test_the_disturbance_estimate_stays_within_its_bounds(jit):
    """A car that keeps a yaw rate far from the model's (the measured state never moves,
    the model predicts r to fall by several rad/s^2) winds the estimate up to the
    configured bound and no further, on both paths."""
    s = NmpcSettings(disturbance_observer=True, disturbance_filter_time_s=0.05,
                     max_disturbance_yaw_rate_radps2=0.7, jit=jit)
    nmpc = RtiNmpc(s)
    x = np.array([17.0, -0.3, 1.2, -4.0, 40.0])
    nmpc.reset(x, (17.0, -0.3))
    for _ in range(30):
        nmpc.step(x)
    assert abs(nmpc.disturbance[2]) == pytest.approx(0.7)
    assert abs(nmpc.disturbance[0]) <= 5.0 and abs(nmpc.disturbance[1]) <= 2.0
