"""Issue 13: one controller configuration on plants it was not tuned on. paper-drift with
the defaults on every built-in non-MuJoCo plant (MuJoCo: test_drift_closed_loop.py)."""

from __future__ import annotations

import pytest

from drift_testbed.experiments.drift import run_drift
from drift_testbed.scenario import load

# Measured (drift-testbed matrix, README "Across plants", main 6d81b6f): CommonRoad no
# longer spins (the sliding tyre) but holds paper-drift only to 0.071 rad: a sustained
# 1.25 s oscillation, throttle 10-80 %, beta +/-0.1 rad around beta_ref. The rear slip
# ratio follows the throttle (0.10 -> 0.36) and the yaw rate follows ~0.4 s later; the
# model's rear force and side-force capacity follow the throttle at once, so each plan
# over-corrects (paper-drift-deep passes at 0.035 rad; 0 QP failures).
COMMONROAD = ("CommonRoad single-track drift model: no spin, but a 1.25 s throttle "
              "oscillation (10-80 %, beta +/-0.1 rad; hold 0.071 rad > 0.05): its rear "
              "slip ratio and yaw rate lag the throttle by ~0.4 s, the model's rear "
              "responds at once (0 QP failures)")


@pytest.mark.slow
@pytest.mark.parametrize("plant", [
    "single-track", "double-track",
    pytest.param("commonroad", marks=pytest.mark.xfail(strict=True, reason=COMMONROAD))])
def test_paper_drift_transfers_to_another_plant(plant):
    m = run_drift(load("paper-drift", plant=plant)).metrics
    assert m["activations"] == 1 and not m["spun_out"]
    # measured: single-track 0.000, double-track 0.004 rad; 0.05 is the MuJoCo tests' bound
    assert m["hold_sideslip_rms_error_rad"] <= 0.05
    assert m["deactivated_at_s"] is not None  # handed back to the driver
    assert m["nmpc"]["qp_failures"] == 0


@pytest.mark.slow
def test_commonroad_holds_the_deep_drift_and_does_not_spin_on_paper_drift():
    # What the sliding tyre changed (before it: both spun). Measured: deep 0.035 rad,
    # paper-drift 0.071 rad (the oscillation above); 0.1 rad is the robustness sweeps'
    # success bound, i.e. a drift held, if not within the matrix's 0.05.
    deep = run_drift(load("paper-drift-deep", plant="commonroad")).metrics
    assert deep["activations"] == 1 and not deep["spun_out"]
    assert deep["hold_sideslip_rms_error_rad"] <= 0.05
    assert deep["deactivated_at_s"] is not None
    m = run_drift(load("paper-drift", plant="commonroad")).metrics
    assert not m["spun_out"] and m["hold_sideslip_rms_error_rad"] <= 0.1
    assert m["deactivated_at_s"] is not None
