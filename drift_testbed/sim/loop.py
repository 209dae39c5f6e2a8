"""The closed loop, written once for every run kind (drift, convergence, benchmarks).

Every controller sample (acados / do-mpc style, explicit):
1. measure [V, beta, r] from the plant (with the plant's sensor latency and noise);
2. read the driver (if any);
3. controller.step -> actuator commands, log columns, plan, events;
4. log one preallocated row (Recorder.write_sample); tell the observer (the row as a
   RowView: the recorded values by column name);
5. end the run if the controller aborted or the task says the car is lost (spin-out);
6. hold the commands for the plant steps of the sample (zero-order hold, Sec. IV).
The plant step count per sample is sample_time / plant step, which must be an
integer (checked here, so the plant clock never drifts from the controller clock).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from controller.errors import ConfigError, StateError
from drift_testbed.controllers.api import Controller
from drift_testbed.events import Event, EventKind, Level, Termination
from drift_testbed.plants.api import Plant
from drift_testbed.plants.timing import plant_steps_per_sample
from drift_testbed.sim.interrupt import SigintFlag, interrupt_text
from drift_testbed.sim.observer import RunInfo, RunObserver
from drift_testbed.sim.recorder import Recorder
from drift_testbed.tasks.api import Task, spin_out

# timeseries.csv columns every run has, in this order (docs/outputs.md);
# the controller's own columns (Controller.log_columns) follow.
LOOP_COLUMNS = [
    "time_s", "speed_mps", "sideslip_rad", "yaw_rate_radps", "speed_ref_mps",
    "sideslip_ref_rad", "driver_steer_rad", "driver_throttle_pct", "applied_steer_rad",
    "applied_throttle_pct", "road_wheel_angle_rad", "active", "solve_time_ms",
    "x_m", "y_m", "heading_rad", "true_speed_mps", "true_sideslip_rad",
]
# Preallocation guard: a run longer than this many samples is refused at load time
# (drift_testbed.scenario), the recorder would need gigabytes.
MAX_SAMPLES = 10_000_000


class EndRun(Exception):  # noqa: N818 - a request, not an error
    """Raised by a driver's sample() to end the run before that sample (the drive's
    window closed, its end key, a full recording): the run ends as
    Termination.ENDED_BY_DRIVER with the reason as its event text, so that a reader
    of metrics.json can tell it from Ctrl-C."""


@dataclasses.dataclass
class LoopResult:
    recorder: Recorder
    events: list[Event]
    termination: Termination
    wall_time_s: float
    #: MuJoCo generalised positions per sample (plants with mjcf_geometry), else None
    qpos: np.ndarray | None
    #: the plant's label, e.g. "mujoco:rwd_car"
    plant_label: str = ""
    #: what `score` made of the run (metrics.json), None without one
    metrics: dict | None = None


def run_closed_loop(plant: Plant, controller: Controller, duration_s: float, *,
                    task: Task | None = None, score=None, driver=None,
                    observer: RunObserver | None = None, info: RunInfo | None = None,
                    progress=None) -> LoopResult:
    """Run plant and controller for duration_s (the plant is already reset).

    task: its get_termination ends the run early (default: tasks.api.spin_out);
    score: score(result) -> metrics dict, computed before the observers close so that
    they can show it (RunObserver.on_result); it becomes result.metrics."""
    terminate = task.get_termination if task is not None else spin_out
    obs = observer or RunObserver()
    ts = controller.sample_time_s
    n_sub = plant_steps_per_sample(ts, plant.timestep_s)
    n_ctrl = int(round(duration_s / ts))
    if n_ctrl > MAX_SAMPLES:
        raise ConfigError(f"duration_s: {duration_s} s is {n_ctrl} samples, more than "
                          f"{MAX_SAMPLES}")
    columns = LOOP_COLUMNS + [c for c in controller.log_columns if c not in LOOP_COLUMNS]
    rec = Recorder(columns, n_ctrl + 1)
    has_qpos = plant.capabilities.mjcf_geometry
    qpos = None
    events: list[Event] = []
    termination = Termination.COMPLETED

    def event(e: Event) -> None:
        events.append(e)
        obs.on_event(e)

    controller.reset(0.0, plant.measure())
    obs.on_start(info or RunInfo("run", ts), plant)
    t_wall = time.perf_counter()
    t = 0.0
    try:
        with SigintFlag() as stop:
            try:
                for k in range(n_ctrl):
                    if stop.requested:
                        raise KeyboardInterrupt
                    t = k * ts
                    y = plant.measure()
                    drv = driver.sample(t) if driver is not None else None
                    out = controller.step(t, y, drv)
                    # the true state in one call (Plant.logged_truth: the accessors')
                    x_m, y_m, heading, wheel_angle, true_v, true_beta = plant.logged_truth()
                    # LOOP_COLUMNS in order, then the controller's log by column index:
                    # no dict per sample (the row reads back as a RowView)
                    row = rec.write_sample(
                        (t, y[0], y[1], y[2], out.speed_ref_mps, out.sideslip_ref_rad,
                         drv.steer_wheel_rad if drv else math.nan,
                         drv.throttle_pct if drv else math.nan,
                         out.steer_wheel_rad, out.throttle_pct, wheel_angle,
                         float(out.active), out.solve_time_ms, x_m, y_m,
                         heading, true_v, true_beta), out.log)
                    if has_qpos:
                        if qpos is None:
                            qpos = np.full((n_ctrl + 1, plant.qpos().size), np.nan)
                        qpos[k] = plant.qpos()
                    for e in out.events:
                        event(e)
                    obs.on_step(row, plant, out)
                    # a spin first: a controller that gives up on a spinning car is a spin
                    lost = terminate(row)
                    if lost is not None:
                        termination = Termination.SPUN_OUT
                        event(lost)
                        break
                    if out.abort is not None:
                        termination = Termination.CONTROLLER_ABORTED
                        break
                    plant.apply(out.road_wheel_angle_cmd_rad, out.throttle_cmd_pct)
                    plant.step(n_sub)
                    if progress is not None and k % 200 == 0:
                        progress(k / n_ctrl, f"t = {t:5.1f} s  mode = {out.mode}")
            except EndRun as exc:
                termination = Termination.ENDED_BY_DRIVER
                event(Event(t, EventKind.ENDED_BY_DRIVER, Level.INFO,
                            f"ended by the driver: {exc}"))
            except KeyboardInterrupt:
                termination = Termination.INTERRUPTED
                event(Event(t, EventKind.INTERRUPTED, Level.WARN, interrupt_text()))
            except StateError as exc:
                termination = Termination.PLANT_STOPPED
                event(Event(plant.time_s, EventKind.PLANT_STOPPED, Level.ERROR,
                            f"plant stopped: {exc}"))
        wall = time.perf_counter() - t_wall
        result = LoopResult(rec, events, termination, wall,
                            qpos[: rec.rows] if qpos is not None else None, plant.label)
        if score is not None:
            result.metrics = score(result)
            obs.on_result(result.metrics)
    finally:
        obs.on_end()
    return result

