"""Paper Sec. IV-B on the MuJoCo plant (nominal parameters), full scenarios.

Each scenario runs once per module (~1-15 s wall each at 5-15x real time): the module
runs on one xdist worker, so that its tests share the runs.
"""

import numpy as np
import pytest

from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load

pytestmark = pytest.mark.xdist_group("drift-closed-loop")

_RUNS = {}

def _run(name):
    if name not in _RUNS:
        _RUNS[name] = run_drift(load(name))
    return _RUNS[name]


@pytest.fixture(scope="module")
def results():
    return lambda name: _run(name).metrics


@pytest.fixture(scope="module")
def recorders():
    return lambda name: _run(name).recorder


@pytest.mark.parametrize("name", ["straight-full-throttle", "normal-cornering"])
def test_no_activation_in_normal_driving(results, name):
    m = results(name)
    assert m["verdict"]["task"] == "quiet-v1"
    assert m["verdict"]["passed"], m["verdict"]["reason"]


def test_no_assist_spins_out(results):
    m = results("no-assist")
    assert m["activations"] == 0
    assert m["spun_out"]
    assert "max_abs_sideslip_rad" in m["verdict"]["failed"]


@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-right"])
def test_assisted_drift_activates_holds_and_releases(results, name):
    m = results(name)
    assert m["activations"] == 1
    assert 5.0 <= m["activated_at_s"] <= 5.3  # within 0.3 s of the full-throttle step
    assert not m["spun_out"]
    assert m["max_abs_sideslip_rad"] > 0.1  # it really drifted
    assert m["deactivated_at_s"] is not None and m["deactivated_at_s"] > 33.0  # wheel centred
    # every QP failure is counted and reported as an event; none may be silent
    failures = [e for e in m["events"] if e["text"].startswith("QP failed")]
    assert len(failures) == m["nmpc"]["qp_failures"]


@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-right"])
def test_car_drives_straight_after_release(results, recorders, name):
    m = results(name)
    rec = recorders(name)
    t = rec.column("time_s")
    # after the handover (1 s) and before the driver resumes at 43 s
    window = (t > m["deactivated_at_s"] + 1.0) & (t < 43.0)
    assert window.sum() > 100
    assert np.max(np.abs(rec.column("sideslip_rad")[window])) < 0.03
    assert np.max(np.abs(rec.column("yaw_rate_radps")[window])) < 0.05
    assert np.all(rec.column("mode")[window] == 0)


@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-right", "paper-drift-deep"])
def test_assisted_drift_passes_the_verdict(results, name):
    # measured (main): hold 0.016 / 0.016 / 0.019 rad, throttle spread 10 / 10 / 6 %, wheel
    # 1.3 / 1.3 / 0.4 rad, overshoot 0.05 / 0.05 / 0.02 rad, settling 0.8 / 0.8 / 2.3 s
    m = results(name)
    assert m["verdict"]["task"] == "drift-v1"
    assert m["verdict"]["passed"], m["verdict"]["reason"]


@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-right"])
def test_no_tyre_chatter_in_the_drift(results, name):
    # the calibrated tyre's target: every tyre on the road on >= 99.5 % of the steps
    # (measured 100 %; the old tyre: ~30 % on the sliding rear), and a yaw rate without
    # step-to-step fuzz during the holds (measured 0.0011-0.0013 rad/s; the old tyre 0.0103)
    m = results(name)
    assert min(m["contact_coverage"].values()) >= 0.995
    assert m["hold_yaw_rate_roughness_radps"] <= 0.01


def test_the_observer_estimate_is_logged_and_zero_for_the_papers_controller(recorders):
    """timeseries.csv shows what the prediction model was corrected by: on paper-drift
    the yaw-rate disturbance moves during the hold (0.5-0.8 rad/s^2 measured); with
    `--controller paper` (no observer) every disturbance column stays 0."""
    rec = recorders("paper-drift")
    dr = rec.column("disturbance_yaw_rate_radps2")
    active = rec.column("active") > 0
    assert np.all(dr[~active & (rec.column("time_s") < 5.0)] == 0.0)  # before activation
    assert np.max(np.abs(dr[active])) > 0.1
    paper = run_drift(load("paper-drift", ["duration_s=8.0"], controller="paper")).recorder
    for c in ("disturbance_speed_mps2", "disturbance_sideslip_radps",
              "disturbance_yaw_rate_radps2"):
        assert np.all(paper.column(c) == 0.0), c
