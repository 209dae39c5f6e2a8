"""The MuJoCo plant's compiled steps (plants/mujoco/stepping.py) against its Python steps.

The Python loop is the reference (the plant as it was stepped before the compiled one
existed); the compiled steps must give the same trajectory bit for bit, with every
per-step feature the wrapper has: the calibrated and the legacy tyre, drag on and
off, steering delay, sensor latency and noise, a friction step and a scaled motor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.compiled import find_compiler
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.plant import MujocoPlant

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def _trajectory(params: MujocoPlantParams, compiled: bool, samples: int = 300) -> np.ndarray:
    """Every sample's MuJoCo state, measurement, torque and contact counts over a
    sine-steered run that floors the throttle at 1 s (wheel spin, drift)."""
    p = MujocoPlant(params)
    assert p._compiled is not None
    if not compiled:
        p._compiled = None
    p.reset(PlanarState(speed_mps=15.0))
    rows = []
    for k in range(samples):
        t = 0.01 * k
        p.apply(0.3 * math.sin(math.pi * t), 100.0 if t > 1.0 else 30.0)
        p.step(7 if k % 50 == 49 else 10)  # also blocks that are not a whole sample
        coverage = list(p.contact_coverage().values())
        rows.append(np.concatenate([p.data.qpos, p.data.qvel, p.data.ctrl, p.measure(),
                                    [p.motor_torque_nm(), p.road_wheel_angle_rad(),
                                     p.time_s], coverage,
                                    p.model.pair_solreffriction[:, 1]]))
    return np.array(rows)


@pytest.mark.parametrize("fields", [
    {},
    {"steering_delay_s": 0.02, "latency_s": 0.013, "noise_sideslip_rad": 0.01},
    {"tyre": "legacy", "drag_area_m2": 0.0},
    {"friction_step_time_s": 1.5, "friction_step_scale": 0.7, "motor_torque_scale": 0.9},
], ids=["default", "delay-latency-noise", "legacy-no-drag", "friction-step-motor"])
def test_compiled_steps_reproduce_the_python_steps_bit_for_bit(fields):
    params = MujocoPlantParams(**fields)
    fast, reference = _trajectory(params, True), _trajectory(params, False)
    assert np.isfinite(reference).all()
    np.testing.assert_array_equal(fast, reference)


def test_the_drag_hypot_is_pythons_correctly_rounded_one():
    """The C drag's hypot is math.hypot's (C's libm differs by an ulp on ~0.4 % of
    inputs, which would make the compiled trajectory drift from the Python one)."""
    import ctypes

    from drift_testbed.plants.mujoco import stepping

    lib = MujocoPlant()._compiled.library._lib
    fn = lib.drift_test_hypot
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
    rng = np.random.default_rng(3)
    xs, ys = rng.normal(size=20000) * 30, rng.normal(size=20000) * 5
    bad = [(x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)
           if fn(x, y) != math.hypot(x, y)]
    assert not bad, f"{len(bad)} differ, e.g. {bad[:3]} ({stepping.__name__})"
