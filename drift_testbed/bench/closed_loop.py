"""Where a closed-loop run's time goes, per plant (`drift-testbed bench`).

One run of a drift scenario (paper-drift by default) on a plant, with timers around
what the loop calls, all from that one run:
- physics: the plant's integrator / engine (MuJoCo's compiled steps around mj_step,
  the double-track car's compiled step, CommonRoad's RK4 steps of vehicle_dynamics_std);
- plant_python: every plant method the loop calls (step, measure, apply, the pose
  accessors), less the physics;
- archive_wheel_data: the plant's wheel_data() that the state archive asks for every
  4th sample (states.npz, for replays);
- nmpc_compiled: the time inside the compiled RTI sample (SolveInfo.compiled_ms; the
  whole RTI step on the interpreted path);
- controller_python: controller.step less nmpc_compiled (supervisor, NMPC glue,
  integrator, equilibrium of the reference for the logs);
- loop_glue: the loop's CPU time less controller.step and the plant methods (the
  row, the recorder, the driver tables, the state archive's own work);
- outputs: timeseries.csv, metrics.json, states.npz, plant.json (no figures), and
  figures: the PNGs (time history, two phase planes), both after the run;
- closed_loop_over_parts = closed loop / (physics + nmpc_compiled): 1.0 would be a loop
  that costs nothing but its physics and its NMPC.
Every part is CPU time of this process (time.process_time), the loop's too (from its
observer's on_start to on_end): on a machine shared with other work, wall time also
counts the time the other processes had the core, at random places in the run. The
loop's wall time is reported beside it (closed_loop_wall_s).

The timers change nothing in the run, but they cost: a process_time call is a system
call (~1-2 us on a loaded VM), about one such call inside each timed window and one
outside it, against the dozen timed calls a sample of ~1-40 us each (the plant's
accessors). Both costs are calibrated on a null function before the run
(timer_in_window_us, timer_outside_window_us) and taken off: each part loses its calls
x the in-window cost and, for the plant and the controller, the outside cost of the
physics or NMPC calls inside them; closed_loop_s is the loop's CPU less every timed
call's two costs (closed_loop_timed_s: as measured). CommonRoad's physics is timed per
RK4 step (its four vehicle_dynamics_std calls with the stage sums), not per call.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path

from drift_testbed.plants.api import Plant
from drift_testbed.runs.drift import run_drift, write_drift_outputs
from drift_testbed.scenario import load
from drift_testbed.sim.observer import RunObserver

PLANT_METHODS = ("step", "measure", "apply", "speed_mps", "sideslip_rad", "yaw_rate_radps",
                 "position_m", "heading_rad", "road_wheel_angle_rad", "qpos",
                 "contact_coverage", "logged_truth")
DEFAULT_PLANTS = ("mujoco", "double-track", "commonroad")


CLOCK = time.process_time


class _Clock:
    def __init__(self):
        self.seconds = 0.0
        self.calls = 0

    def corrected(self, in_window_s: float) -> float:
        """The seconds less the timer's own share of each call's window."""
        return max(0.0, self.seconds - self.calls * in_window_s)

    def wrap(self, fn):
        def timed(*args, **kwargs):
            t0 = CLOCK()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += CLOCK() - t0
                self.calls += 1
        return timed


class _TimedCall:
    """A callable object (the compiled RTI sample) with its calls timed; its other
    attributes (buffers, QP status) read through."""

    def __init__(self, target, clock: _Clock):
        self._target, self._timed = target, clock.wrap(target)

    def __call__(self, *args):
        return self._timed(*args)

    def __getattr__(self, name):
        return getattr(self._target, name)


class _LoopClock(RunObserver):
    """CPU and wall time of the loop itself (on_start is called right before the first
    sample, on_end after the last)."""

    def on_start(self, info, plant) -> None:
        self.cpu0, self.wall0 = CLOCK(), time.perf_counter()

    def on_end(self) -> None:
        self.cpu_s, self.wall_s = CLOCK() - self.cpu0, time.perf_counter() - self.wall0


@contextlib.contextmanager
def _timed_attribute(owner, name: str, clock: _Clock):
    """owner.name timed by clock while the context lasts (a module's function)."""
    original = getattr(owner, name)
    setattr(owner, name, clock.wrap(original))
    try:
        yield True
    finally:
        setattr(owner, name, original)


def _physics_timer(plant, clock: _Clock):
    """A context that times the physics of the built-in plants (bench-only knowledge of
    where it is); it yields False for a plant whose physics cannot be told apart."""
    # here, not at the top: `drift-testbed bench` is built with every command's parser,
    # and the CommonRoad package costs ~0.11 s of import (python -X importtime)
    import mujoco

    from drift_testbed.plants import commonroad
    from drift_testbed.plants.double_track.plant import DoubleTrackPlant
    from drift_testbed.plants.mujoco.plant import MujocoPlant

    if isinstance(plant, MujocoPlant):
        if plant._compiled is None:  # the Python steps: mj_step itself is the physics
            return _timed_attribute(mujoco, "mj_step", clock)
        plant._compiled = clock.wrap(plant._compiled)
        return contextlib.nullcontext(True)
    if isinstance(plant, DoubleTrackPlant):
        plant._models = [(car, clock.wrap(one), clock.wrap(many), *rest)
                         for car, one, many, *rest in plant._models]
        plant._use_model(0)
        return contextlib.nullcontext(True)
    if isinstance(plant, commonroad.CommonRoadPlant):
        # its RK4 steps (4 vehicle_dynamics_std calls and the stage sums, ~5 % of it):
        # a timer per package call (80 000 in 20 s, ~15 us each) would cost a fifth of
        # the physics itself, more than its calibration can be trusted to take off
        plant._rk4 = clock.wrap(plant._rk4)
        return contextlib.nullcontext(True)
    return contextlib.nullcontext(False)


def timer_costs(calls: int = 20000) -> tuple[float, float]:
    """(in its window, outside it): what timing a call adds, calibrated on a null
    function (the smallest of three calibrations: the others were interrupted). The
    outside share lands in the caller's window (a timed physics call inside the timed
    plant.step)."""
    inside = outside = float("inf")
    n = calls // 3
    for _ in range(3):
        def null(x, u, p):  # called like the physics (vehicle_dynamics_std(x, u, p))
            return None
        t0 = CLOCK()
        for _ in range(n):
            null(1, 2, 3)
        plain = CLOCK() - t0
        clock = _Clock()
        timed = clock.wrap(null)
        t0 = CLOCK()
        for _ in range(n):
            timed(1, 2, 3)
        total = CLOCK() - t0
        inside = min(inside, clock.seconds / n)
        outside = min(outside, max(0.0, (total - plain) / n - clock.seconds / n))
    return inside, outside


def bench_closed_loop(plant_name: str, scenario: str = "paper-drift",
                      duration_s: float | None = 20.0, figures: bool = True) -> dict:
    """The decomposition of one run of `scenario` on `plant_name` (module docstring)."""
    overrides = [] if duration_s is None else [f"duration_s={duration_s}"]
    sc = load(scenario, overrides, plant=plant_name)
    in_window, out_window = timer_costs()
    physics, plant_calls, ctrl_calls, wheels = _Clock(), _Clock(), _Clock(), _Clock()
    nmpc_clock = _Clock()
    stack = contextlib.ExitStack()
    separable = []
    timed = [physics, plant_calls, ctrl_calls, wheels]  # the clocks whose calls are wrapped

    def instrument(plant, controller):
        separable.append(stack.enter_context(_physics_timer(plant, physics)))
        for name in PLANT_METHODS:
            # Plant's default logged_truth calls the timed accessors: timed once, by them
            if name == "logged_truth" and type(plant).logged_truth is Plant.logged_truth:
                continue
            if hasattr(plant, name):
                setattr(plant, name, plant_calls.wrap(getattr(plant, name)))
        if hasattr(plant, "wheel_data"):
            plant.wheel_data = wheels.wrap(plant.wheel_data)
        inner = getattr(controller, "nmpc", None)
        if inner is not None:
            compiled = getattr(inner, "_sample", None)
            if compiled is not None:  # the compiled RTI sample: its C call, timed
                inner._sample = _TimedCall(compiled, nmpc_clock)
                timed.append(nmpc_clock)
            step = inner.step

            def nmpc_step(state):
                out = step(state)
                if compiled is None:  # interpreted: the whole RTI step (wall clock)
                    nmpc_clock.seconds += 1e-3 * inner.last_info.total_ms
                nmpc_clock.calls += compiled is None
                return out
            inner.step = nmpc_step
        controller.step = ctrl_calls.wrap(controller.step)

    loop_clock = _LoopClock()
    with stack:
        result = run_drift(sc, observer=loop_clock, setup=instrument)
    m = result.metrics
    timer_s = sum(c.calls for c in timed) * (in_window + out_window)
    wall = max(0.0, loop_clock.cpu_s - timer_s)  # the loop less what its timers cost
    # each part less its timers' cost: its own calls' in-window share and, for the plant
    # and the controller, the outside share of the physics and NMPC calls they contain
    nmpc_s = nmpc_clock.corrected(in_window if nmpc_clock in timed else 0.0)
    phys_s = physics.corrected(in_window) if separable and separable[0] else None
    plant_s = plant_calls.corrected(in_window + out_window * physics.calls / max(
        plant_calls.calls, 1))
    nested = nmpc_clock.calls if nmpc_clock in timed else 0
    ctrl_s = ctrl_calls.corrected(in_window + out_window * nested / max(ctrl_calls.calls, 1))
    wheels_s = wheels.corrected(in_window)
    with tempfile.TemporaryDirectory(prefix="drift-testbed-bench-") as tmp:
        t0 = CLOCK()
        write_drift_outputs(Path(tmp), sc, result, plots=False)
        outputs_s = CLOCK() - t0
        figures_s = None
        if figures:
            # matplotlib only when figures are asked for (not in every command's start)
            from drift_testbed.viz.plots import drift_figures

            t0 = CLOCK()
            drift_figures(Path(tmp), sc, result.recorder, m)
            figures_s = CLOCK() - t0
    parts = (phys_s or 0.0) + nmpc_s
    return {
        "scenario": scenario, "plant": m["plant"], "sim_s": m["sim_duration_s"],
        "termination": m["termination"], "activated_at_s": m["activated_at_s"],
        "max_abs_sideslip_rad": m["max_abs_sideslip_rad"], "closed_loop_s": wall,
        "closed_loop_wall_s": loop_clock.wall_s, "closed_loop_timed_s": loop_clock.cpu_s,
        "timer_in_window_us": 1e6 * in_window, "timer_outside_window_us": 1e6 * out_window,
        "real_time_factor_cpu": m["sim_duration_s"] / wall,
        "real_time_factor": m["real_time_factor"],
        "physics_s": phys_s,
        "plant_python_s": max(0.0, plant_s - (phys_s or 0.0)),
        "nmpc_compiled_s": nmpc_s, "nmpc_solves": nmpc_clock.calls,
        "controller_python_s": max(0.0, ctrl_s - nmpc_s),
        "archive_wheel_data_s": wheels_s,
        "loop_glue_s": max(0.0, wall - ctrl_s - plant_s - wheels_s),
        "outputs_s": outputs_s, "figures_s": figures_s,
        "closed_loop_over_parts": wall / parts if phys_s is not None and parts > 0 else None,
    }


def plant_alone_factor(plant_name: str, duration_s: float = 5.0) -> float:
    """Real-time factor of the plant alone (plants.timing's scripted input), after a
    warm-up second."""
    from drift_testbed.plants import make_plant
    from drift_testbed.plants.timing import scripted_real_time_factor

    plant = make_plant(plant_name)
    scripted_real_time_factor(plant, 1.0)
    return scripted_real_time_factor(plant, duration_s)
