"""The scripted driver of the scenarios: time tables (drift_testbed.scenario.DriverTable)."""

from __future__ import annotations

import abc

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
        # arrays once (np.interp converts tuples at every call: work growing with the
        # table's length, up to 100 000 points)
        self._steer = (np.asarray(table.steer_time_s, float),
                       np.asarray(table.steer_wheel_rad, float))
        self._pedal = (np.asarray(table.throttle_time_s, float),
                       np.asarray(table.throttle_pct, float))

    def sample(self, time_s: float) -> DriverInput:
        tb = self.table
        if tb.interpolation == "hold":
            steer = table_value(time_s, *self._steer, "hold")
            throttle = table_value(time_s, *self._pedal, "hold")
            return DriverInput(steer_wheel_rad=steer, throttle_pct=throttle,
                               held_steer_wheel_rad=steer, held_throttle_pct=throttle)
        ahead = time_s + self.half
        return DriverInput(
            steer_wheel_rad=float(np.interp(time_s, *self._steer)),
            throttle_pct=float(np.interp(time_s, *self._pedal)),
            held_steer_wheel_rad=float(np.interp(ahead, *self._steer)),
            held_throttle_pct=float(np.interp(ahead, *self._pedal)))
