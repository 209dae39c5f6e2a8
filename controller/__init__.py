"""Assisted-drifting controller: single-track model, drift equilibria, RTI NMPC, supervisor.

Nothing in this package knows about MuJoCo or Rerun: any plant that reports
speed V, sideslip beta and yaw rate r can be driven by it.
"""

from controller.vehicle import MotorParams, VehicleParams

__all__ = ["MotorParams", "VehicleParams"]
