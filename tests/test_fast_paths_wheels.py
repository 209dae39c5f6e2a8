"""Round 5's fast paths against their reference paths, bit for bit (docs/performance.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.plant import MujocoPlant

WHEEL_FIELDS = ("slip_ratio", "slip_angle_rad", "normal_load_n", "longitudinal_force_n",
                "lateral_force_n", "in_contact")


def _same_wheels(a, b, where) -> None:
    assert (a.names, a.axles) == (b.names, b.axles)
    for field in WHEEL_FIELDS:
        x, y = np.asarray(getattr(a, field)), np.asarray(getattr(b, field))
        assert x.dtype == y.dtype and x.shape == y.shape == (4,), (where, field)
        assert x.tobytes() == y.tobytes(), (where, field, x, y)


def test_the_compiled_wheel_data_is_the_python_bit_for_bit():
    """Over a run that drifts, spins the rear wheels and then leaves the road, the C
    wheel data gives the Python's every number and contact flag, whichever runs first,
    and leaves the plant's run unchanged (it works on the scratch copy)."""
    p = MujocoPlant()
    if p._compiled_wheels is None:
        pytest.skip("no C compiler or no MuJoCo headers: only the Python path exists")
    twin = MujocoPlant()
    p.reset(PlanarState(speed_mps=15.0))
    twin.reset(PlanarState(speed_mps=15.0))
    for k in range(300):
        for plant in (p, twin):
            plant.apply(0.3 * math.sin(0.03 * k), 100.0 if k > 80 else 30.0)
            plant.step(10)
        if k % 3 == 0:  # the archive's cadence is every 4th sample; 3 walks both orders
            if k % 2:
                fast, ref = p.wheel_data(), p._wheel_data_python()
            else:
                ref, fast = p._wheel_data_python(), p.wheel_data()
            _same_wheels(fast, ref, k)
        assert p.data.qpos.tobytes() == twin.data.qpos.tobytes(), k  # twin never asked
    assert abs(p.sideslip_rad()) > 0.1  # the run drifted
    spin = np.abs(p.wheel_data().slip_ratio)
    assert spin.max() > 0.05  # and a wheel slipped
    p.data.qpos[2] += 0.5  # lifted off the road: no contact, zero forces
    fast, ref = p.wheel_data(), p._wheel_data_python()
    _same_wheels(fast, ref, "lifted")
    assert not fast.in_contact.any() and not fast.normal_load_n.any()


def test_the_compiled_wheel_data_returns_fresh_arrays():
    """The archive keeps every WheelData it is given: a later call must not change it."""
    p = MujocoPlant()
    p.reset(PlanarState(speed_mps=10.0))
    first = p.wheel_data()
    kept = [np.array(getattr(first, f)) for f in WHEEL_FIELDS]
    p.apply(0.2, 80.0)
    p.step(50)
    p.wheel_data()
    for field, was in zip(WHEEL_FIELDS, kept, strict=True):
        assert np.asarray(getattr(first, field)).tobytes() == was.tobytes(), field
