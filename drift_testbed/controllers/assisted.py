"""The paper's assisted-drifting controller: supervisor + velocity-form RTI NMPC +
by-wire mappings (Sec. III), one sample at a time.

Every sample: the supervisor decides who drives from the measurement and the
driver's input (activation on full throttle with |r| > lambda r_ss,max, the
deactivation dwell, the handover blend); while the controller has authority
the NMPC runs one RTI step (observe, prepare, feedback, shift) on
[V, beta, r, delta_c, tau_c], and its rates are integrated into the commanded
steering-wheel angle and throttle (the paper's integrator block). What reaches
the actuators is the by-wire blend of driver and controller, held over the
sample at its mid-sample value (CommandIntegrator.hold_mid_sample).
"""

from __future__ import annotations

import math

import numpy as np

from controller.equilibrium import EquilibriumSolver, in_domain
from controller.errors import StateError
from controller.friction import FrictionEstimatorSettings, make_friction_estimator
from controller.nmpc import RtiNmpc
from controller.supervisor import Mode, Supervisor, blend
from drift_testbed.controllers.api import MODE_CODES, Controller, ControlOutput, DriverInput
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.controllers.registry import ControllerSpec
from drift_testbed.events import Event, EventKind, Level

# the solver columns every NMPC-based controller logs (fixed_reference.py too)
SOLVER_COLUMNS = ("preparation_ms", "feedback_ms", "qp_iterations", "qp_failed", "cost")


# the offset-free observer's estimate (zeros when it is off), so a run shows what the
# prediction model was corrected by at each sample
DISTURBANCE_COLUMNS = ("disturbance_speed_mps2", "disturbance_sideslip_radps",
                       "disturbance_yaw_rate_radps2")


def solver_log(info) -> dict:
    """The SOLVER_COLUMNS of one RTI step's SolveInfo."""
    return {"preparation_ms": info.preparation_ms, "feedback_ms": info.feedback_ms,
            "qp_iterations": info.qp_iterations, "qp_failed": float(not info.success),
            "cost": info.cost}


def qp_failure_event(time_s: float, info) -> Event:
    return Event(time_s, EventKind.QP_FAILED, Level.WARN,
                 f"QP failed (status {info.qp_status}): shifted previous plan applied")


class AssistedDriftController(Controller):
    log_columns = SOLVER_COLUMNS + ("mode", "yaw_rate_eq_radps", "yaw_rate_activation_radps",
                                    "friction_front", "friction_rear",
                                    *DISTURBANCE_COLUMNS)

    def __init__(self, vehicle, nmpc_settings, supervisor_settings, estimator_settings=None):
        self.vehicle = vehicle
        self.sample_time_s = nmpc_settings.sample_time_s
        self.supervisor = Supervisor(supervisor_settings, vehicle)
        self.nmpc = RtiNmpc(nmpc_settings, vehicle)
        settings = estimator_settings or FrictionEstimatorSettings()
        # runs in every mode, so that the estimate has seen the approach at activation
        self.friction = (make_friction_estimator(settings, vehicle, self.sample_time_s,
                                                 compiled=nmpc_settings.jit)
                         if settings.friction_adaptation else None)
        self._hand_over = self.friction is not None and settings.hand_over_disturbance
        self._hand_over_budget = np.zeros(3)
        self.cmds = CommandIntegrator(nmpc_settings, 0.0, 0.0)
        self._anchor_time_s = nmpc_settings.throttle_variation_filter_time_s
        self._anchor = 0.0
        self._equilibria = _EquilibriumCache(EquilibriumSolver(vehicle, compiled=nmpc_settings.jit))

    def step(self, time_s: float, measurement, driver: DriverInput | None) -> ControlOutput:
        if driver is None:
            raise ValueError("the assisted controller needs a driver")
        t, (v, beta, r) = time_s, measurement
        d_steer, d_thr = driver.steer_wheel_rad, driver.throttle_pct
        sup, cmds = self.supervisor, self.cmds
        if self.friction is not None:
            mu = self.friction.update(measurement, self.nmpc.disturbance)
            if self._hand_over:
                self._hand_over_disturbance(mu)
            self.nmpc.set_friction(*mu)
        dec = sup.update(t, v, beta, r, d_steer, d_thr)
        events: list[Event] = []
        if dec.just_activated:
            cmds.set(d_steer, d_thr)
            self._anchor = d_thr
            self.nmpc.reset(np.array([v, beta, r, d_steer, d_thr]),
                            (dec.speed_ref_mps, dec.sideslip_ref_rad))
            events.append(Event(t, EventKind.ACTIVATED, Level.INFO,
                                f"activated: V_ref = {dec.speed_ref_mps:.2f} m/s, |r| = "
                                f"{abs(r):.3f} > lambda r_ss,max = "
                                f"{dec.activation_yaw_rate_radps:.3f} rad/s"))
        if dec.just_deactivated:
            events.append(Event(t, EventKind.DEACTIVATED, Level.INFO,
                                "deactivation condition held: handing authority back to the "
                                "driver"))
        out = ControlOutput(0.0, 0.0, 0.0, 0.0, mode=dec.mode.value,
                            active=dec.mode is not Mode.DRIVER, events=events,
                            log={"mode": MODE_CODES[dec.mode],
                                 "yaw_rate_activation_radps": dec.activation_yaw_rate_radps})
        u = np.zeros(2)
        if out.active:
            u = self._nmpc_sample(t, dec, (v, beta, r), out)
        weight = dec.driver_weight if sup.mode is not Mode.DRIVER else 1.0
        out.steer_wheel_rad = blend(d_steer, cmds.steer_wheel_rad, weight)
        out.throttle_pct = blend(d_thr, cmds.throttle_pct, weight)
        held = (cmds.steer_wheel_rad, cmds.throttle_pct) if sup.mode is Mode.DRIVER else \
            cmds.hold_mid_sample(u, self.sample_time_s)
        held_steer = blend(driver.held_steer_wheel_rad, held[0], weight)
        out.road_wheel_angle_cmd_rad = self.vehicle.steering_ratio * held_steer
        out.throttle_cmd_pct = blend(driver.held_throttle_pct, held[1], weight)
        mu = self.nmpc.friction
        out.log.update(friction_front=mu[0], friction_rear=mu[1])
        out.log.update(zip(DISTURBANCE_COLUMNS, self.nmpc.disturbance.tolist(), strict=True))
        if self.friction is not None:
            self.friction.hold(measurement, held_steer, out.throttle_cmd_pct)
        return out

    def _hand_over_disturbance(self, mu) -> None:
        """The part of the observer's disturbance that the friction estimate now explains,
        taken out of the disturbance: what the observer learnt while the estimate could not
        learn (its gates shut: the initiation, a building slide). Why: both estimates fit
        the same error, the observer from the start, the estimate once the slide is steady;
        without this the error is counted twice until the observer unlearns it (MuJoCo on
        mu x 0.9: beta 0.06 rad off the request for ~5 s, the first request settled in 5.7
        s; with it 0.8 s). Per channel, the disturbance moves towards 0 by at most what the
        model's rates at the state moved (controller.nmpc.RtiNmpc.friction_rate_change)
        and never past 0; the budget is the disturbance when the estimate last stood still,
        so that what both learn at the same time (a friction step mid-drift) is not taken
        twice the other way."""
        d = self.nmpc.disturbance
        if not self.friction.learning:
            self._hand_over_budget = np.abs(d)
            return
        now = self.nmpc.friction
        if mu[0] == now[0] and mu[1] == now[1]:
            return
        delta = self.nmpc.friction_rate_change(*mu)
        take = np.where(d * delta > 0, np.minimum(np.minimum(np.abs(delta), np.abs(d)),
                                                  self._hand_over_budget), 0.0)
        self.nmpc.disturbance = d - np.sign(d) * take
        self._hand_over_budget = self._hand_over_budget - take

    def _nmpc_sample(self, t: float, dec, measured, out: ControlOutput) -> np.ndarray:
        """One RTI step while the controller has authority; fills `out`'s references,
        solver columns and plan. A state outside the model aborts (driver drives)."""
        out.speed_ref_mps, out.sideslip_ref_rad = dec.speed_ref_mps, dec.sideslip_ref_rad
        r_eq = self._equilibria.get(dec.speed_ref_mps, dec.sideslip_ref_rad)
        out.log["yaw_rate_eq_radps"] = math.nan if r_eq is None else r_eq
        # the throttle-variation cost's anchor: the applied throttle, low-pass filtered
        self._anchor += min(1.0, self.sample_time_s / self._anchor_time_s) * (
            self.cmds.throttle_pct - self._anchor)
        try:
            self.nmpc.set_throttle_anchor(self._anchor)
            self.nmpc.set_reference(dec.speed_ref_mps, dec.sideslip_ref_rad)
            u, info = self.nmpc.step(np.array([*measured, self.cmds.steer_wheel_rad,
                                               self.cmds.throttle_pct]))
        except StateError as exc:
            self.supervisor.abort()
            out.abort = f"controller aborted, driver has authority: {exc}"
            out.events.append(Event(t, EventKind.CONTROLLER_ABORTED, Level.WARN, out.abort))
            return np.zeros(2)
        out.solve_time_ms = info.total_ms
        out.log.update(solver_log(info))
        if not info.success:
            out.events.append(qp_failure_event(t, info))
        out.plan = self.nmpc.predicted_states
        out.plan_times_s = _plan_times(self.nmpc)
        return u


def _plan_times(nmpc) -> np.ndarray:
    times = getattr(nmpc, "predicted_times_s", None)
    if times is not None:
        return np.asarray(times)
    return np.arange(nmpc.n + 1) * nmpc.settings.sample_time_s


class _EquilibriumCache:
    """The drift equilibrium's yaw rate at the current references, re-solved only when they
    move (by more than 5e-3 rad or 5e-2 m/s), from the previous one (a Newton solve,
    EquilibriumSolver.track_root). It is only logged (r_eq in plots and recordings), so
    that resolution is plenty, and so are the last digits track_root may change (~1e-13
    rad/s against scipy's root; docs/performance.md)."""

    def __init__(self, solver):
        self.solver = solver
        self._key = None
        self._z = None  # [r, delta, F_xr] of the last equilibrium

    def get(self, speed_ref: float, sideslip_ref: float) -> float | None:
        """The drift equilibrium's yaw rate near the reference, None if there is none; a
        reference outside the model's domain (a spinning car's beta, which the
        supervisor's ramps start from) has none, instead of being a configuration error."""
        if not in_domain(speed_ref, sideslip_ref):
            self._key = self._z = None
            return None
        key = (speed_ref, sideslip_ref)
        if self._key is None or abs(key[0] - self._key[0]) > 5e-2 or abs(
                key[1] - self._key[1]) > 5e-3:
            self._z = self.solver.track_root(speed_ref, sideslip_ref, self._z)
            self._key = key
        return None if self._z is None else float(self._z[0])


SPEC = ControllerSpec(
    name="assisted",
    build=lambda sc: AssistedDriftController(sc.vehicle, sc.nmpc, sc.supervisor, sc.estimator),
    description="the paper's supervisor + velocity-form RTI NMPC with this project's "
                "additions (docs/design-choices.md; settings: [nmpc], [supervisor], [estimator], "
                "model: [vehicle])",
)
