"""One controller configuration on plants it was not tuned on: paper-drift with the
defaults on every built-in non-MuJoCo plant (MuJoCo: test_drift_closed_loop.py), judged by
the scenario's one verdict (drift-v1, drift_testbed.tasks.drift)."""

from __future__ import annotations

import pytest

from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load


def _verdict(name: str, plant: str) -> dict:
    return run_drift(load(name, plant=plant)).metrics["verdict"]


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["single-track", "double-track"])
@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-deep"])
def test_the_drift_transfers_to_another_plant(name, plant):
    verdict = _verdict(name, plant)
    assert verdict["passed"], verdict["reason"]


# Measured (drift-testbed matrix, main): the CommonRoad car holds beta within 0.046 rad RMS
# but in a 0.6 Hz limit cycle, applied throttle 5-95 % spread 61 % (> 25), wheel 4.5 rad
# (> 2), an initiation that swings 0.17 rad past the request (> 0.1) and settles in 9.6 s
# (> 3); deep: throttle 32 %, wheel 2.3 rad, overshoot 0.14 rad, settling 4.8 s. The rear
# slip ratio follows the throttle ~0.4 s late, the model's rear force at once
# (docs/results/across-plants.md).
@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="CommonRoad: a throttle/steering limit cycle, not a "
                   "steady drift (paper-drift: throttle spread 77 %, wheel 5.1 rad, hold "
                   "0.101 rad; -deep: 32 %, 4.1 rad, 0.059 rad; main d654cc5)")
@pytest.mark.parametrize("name", ["paper-drift", "paper-drift-deep"])
def test_commonroad_holds_a_steady_drift(name):
    verdict = _verdict(name, "commonroad")
    assert verdict["passed"], verdict["reason"]
