"""No assistance: the driver's wheel and pedal go straight to the actuators."""

from __future__ import annotations

from controller.vehicle import VehicleParams
from drift_testbed.controllers.api import Controller, ControlOutput, DriverInput
from drift_testbed.controllers.registry import ControllerSpec


class DriverPassThrough(Controller):
    """Steer-by-wire and drive-by-wire with the driver's inputs only (road-wheel angle =
    steering ratio x steering-wheel angle)."""

    def __init__(self, vehicle: VehicleParams, sample_time_s: float):
        self.steering_ratio = vehicle.steering_ratio
        self.sample_time_s = sample_time_s

    def step(self, time_s, measurement, driver: DriverInput | None) -> ControlOutput:
        if driver is None:
            return ControlOutput(0.0, 0.0, 0.0, 0.0)
        return ControlOutput(
            steer_wheel_rad=driver.steer_wheel_rad, throttle_pct=driver.throttle_pct,
            road_wheel_angle_cmd_rad=self.steering_ratio * driver.held_steer_wheel_rad,
            throttle_cmd_pct=driver.held_throttle_pct)


SPEC = ControllerSpec(
    name="driver",
    build=lambda scenario: DriverPassThrough(scenario.vehicle, scenario.nmpc.sample_time_s),
    description="no assistance: the driver's wheel and pedal reach the actuators unchanged",
    assists=False,
)
