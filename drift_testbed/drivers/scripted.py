"""The scripted driver of the scenarios: time tables (drift_testbed.scenario.DriverTable)."""

from __future__ import annotations

import abc
import bisect
import math

import numpy as np

from drift_testbed.controllers.api import DriverInput
from drift_testbed.scenario import table_value


class Driver(abc.ABC):
    @abc.abstractmethod
    def sample(self, time_s: float) -> DriverInput:
        """The driver's input at a controller sample."""


class ScriptedDriver(Driver):
    """Reads a scenario's [driver] tables, held constant past their ends.

    interpolation "linear": the held value of a sample is the table half a sample ahead,
    so what the actuators hold over the sample matches the table's ramp on average.
    interpolation "hold": a sample reads the table at its own instant and holds that
    value (a recorded drive replays the samples it recorded, exactly)."""

    def __init__(self, table, sample_time_s: float):
        self.table = table
        self.half = sample_time_s / 2
        # arrays once for "hold" (np.searchsorted), float lists for interp_scalar
        self._steer = (np.asarray(table.steer_time_s, float),
                       np.asarray(table.steer_wheel_rad, float))
        self._pedal = (np.asarray(table.throttle_time_s, float),
                       np.asarray(table.throttle_pct, float))
        self._steer_lists = tuple(a.tolist() for a in self._steer)
        self._pedal_lists = tuple(a.tolist() for a in self._pedal)

    def sample(self, time_s: float) -> DriverInput:
        tb = self.table
        if tb.interpolation == "hold":
            steer = table_value(time_s, *self._steer, "hold")
            throttle = table_value(time_s, *self._pedal, "hold")
            return DriverInput(steer_wheel_rad=steer, throttle_pct=throttle,
                               held_steer_wheel_rad=steer, held_throttle_pct=throttle)
        ahead = time_s + self.half
        steer, pedal = self._steer_lists, self._pedal_lists
        return DriverInput(
            steer_wheel_rad=interp_scalar(time_s, *steer),
            throttle_pct=interp_scalar(time_s, *pedal),
            held_steer_wheel_rad=interp_scalar(ahead, *steer),
            held_throttle_pct=interp_scalar(ahead, *pedal))


def interp_scalar(x: float, xp: list[float], fp: list[float]) -> float:
    """float(np.interp(x, xp, fp)) for one x and non-decreasing float lists, bit for bit
    (numpy's own branches and operations, arr_interp in numpy/_core/src/multiarray/
    compiled_base.c; no FMA: numpy's baseline build has none) at ~0.4 us instead of
    ~2 us a call (tests/test_fast_paths.py compares them)."""
    n = len(xp)
    if n == 1:
        return fp[0]  # numpy: left below, right above, fp[0] at the point: all fp[0]
    if math.isnan(x):
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[-1]:
        return fp[-1]
    j = bisect.bisect_right(xp, x) - 1  # xp[j] <= x < xp[j + 1]
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if math.isnan(value):  # numpy: from the other end, then the flat segment's value
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(value) and fp[j] == fp[j + 1]:
            value = fp[j]
    return value
