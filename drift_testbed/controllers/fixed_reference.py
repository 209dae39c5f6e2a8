"""The NMPC on its own, with fixed references and authority from t = 0 (paper Sec. IV-A:
does it find the drift equilibrium by itself?)."""

from __future__ import annotations

import numpy as np

from controller.errors import StateError
from controller.nmpc import RtiNmpc
from drift_testbed.controllers.api import Controller, ControlOutput
from drift_testbed.controllers.assisted import SOLVER_COLUMNS, qp_failure_event, solver_log
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.events import Event, EventKind, Level


class FixedReferenceNmpc(Controller):
    """RTI NMPC tracking (V_ref, beta_ref), starting from the commands (delta_c, tau_c)."""

    log_columns = SOLVER_COLUMNS

    def __init__(self, nmpc: RtiNmpc, reference: tuple[float, float],
                 steer_wheel_rad: float, throttle_pct: float):
        self.nmpc = nmpc
        self.reference = reference
        self.sample_time_s = nmpc.settings.sample_time_s
        self.steering_ratio = nmpc.vehicle.steering_ratio
        self.cmds = CommandIntegrator(nmpc.settings, steer_wheel_rad, throttle_pct)

    def reset(self, time_s, measurement) -> None:
        self.nmpc.reset(np.concatenate([measurement, self.cmds.value]), self.reference)

    def step(self, time_s, measurement, driver=None) -> ControlOutput:
        applied = self.cmds.value.copy()
        try:
            u, info = self.nmpc.step(np.concatenate([measurement, applied]))
        except StateError as exc:  # the state left the model (e.g. |beta| -> pi/2)
            reason = f"controller aborted: {exc}"
            return ControlOutput(
                float(applied[0]), float(applied[1]), self.steering_ratio * float(applied[0]),
                float(applied[1]), mode="active", active=True, abort=reason,
                events=[Event(time_s, EventKind.CONTROLLER_ABORTED, Level.WARN, reason)])
        held = self.cmds.hold_mid_sample(u, self.sample_time_s)
        out = ControlOutput(
            steer_wheel_rad=float(applied[0]), throttle_pct=float(applied[1]),
            road_wheel_angle_cmd_rad=self.steering_ratio * float(held[0]),
            throttle_cmd_pct=float(held[1]), mode="active", active=True,
            speed_ref_mps=self.reference[0], sideslip_ref_rad=self.reference[1],
            solve_time_ms=info.total_ms, log=solver_log(info),
            plan=self.nmpc.predicted_states)
        if not info.success:
            out.events.append(qp_failure_event(time_s, info))
        return out
