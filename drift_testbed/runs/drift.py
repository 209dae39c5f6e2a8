"""Paper Sec. IV-B: a scripted driver and a controller on a plant, from a scenario.

The scenario names the plant and the controller (both registered); this module
builds them, runs the one closed loop (drift_testbed.sim.loop) and turns the
result into metrics and files.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from drift_testbed.controllers.registry import build_controller
from drift_testbed.drivers import ScriptedDriver
from drift_testbed.events import Termination
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import json_text, write_npz
from drift_testbed.plants.api import PlanarState
from drift_testbed.run_folder import RunFolderWriter
from drift_testbed.scenario import Scenario, load
from drift_testbed.sim import interrupt
from drift_testbed.sim.archive import StateArchive
from drift_testbed.sim.loop import run_closed_loop
from drift_testbed.sim.observer import ObserverGroup, RunInfo, RunObserver
from drift_testbed.sim.recorder import Recorder
from drift_testbed.tasks.api import verdict_line

# Exit codes of `drift-testbed run` (README "Exit codes"). A spin-out is a result of the
# experiment, not a failure of the run, so it exits 0 like a completed run. An interrupted
# run exits 128 + the signal: 130 (Ctrl-C) here, 143 for SIGTERM (sim.interrupt.exit_code).
EXIT_CODES = {Termination.COMPLETED: 0, Termination.SPUN_OUT: 0,
              Termination.PLANT_STOPPED: 3, Termination.CONTROLLER_ABORTED: 4,
              Termination.INTERRUPTED: 130, Termination.ENDED_BY_DRIVER: 0}
EXIT_NO_SUCCESSFUL_QP = 4


@dataclasses.dataclass
class DriftResult:
    recorder: Recorder
    metrics: dict
    termination: Termination
    qpos: np.ndarray | None
    #: states.npz entries of the run's StateArchive (plans, wheel data), for replays
    archive: dict | None = None

    @property
    def interrupted(self) -> bool:
        return self.termination is Termination.INTERRUPTED


def run_drift(scenario: Scenario, observer: RunObserver | None = None,
              progress=None, setup=None) -> DriftResult:
    """Run a drift scenario to its end (or Ctrl-C, spin-out, plant stop). setup(plant,
    controller), if given, is called once both are built (the bench's timers)."""
    plant = scenario.build_plant()
    plant.reset(PlanarState(speed_mps=scenario.initial_speed_mps))
    controller = build_controller(scenario)
    if setup is not None:
        setup(plant, controller)
    driver = ScriptedDriver(scenario.driver, controller.sample_time_s)
    info = RunInfo(scenario.name, controller.sample_time_s, plant.label, scenario.controller)
    archive = StateArchive()
    loop = run_closed_loop(plant, controller, scenario.duration_s, task=scenario.task,
                           score=lambda res: score_run(scenario, res, plant), driver=driver,
                           observer=ObserverGroup(archive, observer), info=info,
                           progress=progress)
    return DriftResult(loop.recorder, loop.metrics, loop.termination, loop.qpos,
                       archive.arrays())


def score_run(scenario: Scenario, loop, plant) -> dict:
    """metrics.json of a finished drift run: the scenario's task's metrics and verdict,
    and what the plant reports of itself (contact coverage)."""
    metrics = scenario.task.score(scenario, loop)
    if plant.capabilities.contact_coverage:
        metrics["contact_coverage"] = plant.contact_coverage()
    return metrics


def run_health(metrics: dict) -> tuple[int, str | None]:
    """(exit code, one-line reason) of a finished drift run: a run whose plant stopped,
    whose controller aborted, or whose NMPC never produced a successful QP while it had
    authority, failed, even though its files were written."""
    term = Termination(metrics["termination"])
    if term is Termination.PLANT_STOPPED or term is Termination.CONTROLLER_ABORTED:
        last = next((e["text"] for e in reversed(metrics["events"])
                     if e["kind"] == term.value), term.value)
        return EXIT_CODES[term], last
    nmpc = metrics.get("nmpc")
    if nmpc and nmpc["solves"] > 0 and nmpc["successful_solves"] == 0:
        return EXIT_NO_SUCCESSFUL_QP, (f"the NMPC solved no QP successfully in "
                                       f"{nmpc['solves']} samples with authority")
    return EXIT_CODES[term], None


def write_drift_outputs(out: Path, scenario: Scenario, result: DriftResult,
                        plots: bool = True, extra_files: dict[str, bytes] | None = None,
                        durable: bool = True) -> None:
    """timeseries.csv, metrics.json, states.npz, plant.json, `extra_files` (a drive's
    drive.toml) and (unless plots=False) the figures, as a complete run folder
    (drift_testbed.run_folder: each file renamed into place, complete.json last;
    durable=False: without the flushes to the disk, for a folder read back and removed)."""
    rec = result.recorder
    arrays = {"time_s": rec.column("time_s"), "x_m": rec.column("x_m"),
              "y_m": rec.column("y_m"), "heading_rad": rec.column("heading_rad"),
              "plant": np.array(scenario.plant_name)}
    model = getattr(scenario.plant, "model", None)
    if result.qpos is not None and isinstance(model, str):
        arrays["qpos"] = result.qpos
        arrays["model_name"] = np.array(model)
    arrays.update(result.archive or {})
    with RunFolderWriter(out, "drift", durable=durable) as w:
        with w.file("timeseries.csv") as path:
            rec.write_csv(path)
        for name, blob in (extra_files or {}).items():
            w.write_bytes(name, blob)
        with w.file("states.npz") as path, open(path, "wb") as fh:
            write_npz(fh, arrays)
        # what a replay needs to rebuild the run's own car (drift_testbed.plants.make_plant)
        w.write_bytes("plant.json", (json.dumps(plant_record(scenario), indent=1)
                                     + "\n").encode())
        w.write_bytes("metrics.json", json_text(result.metrics).encode())
        if plots:
            # imported here: matplotlib costs 0.6-3 s (drift_testbed.viz.pyplot), which
            # --no-plots runs and sweep workers never pay
            from drift_testbed.viz.plots import drift_figures

            with w.folder("the figures", first="time_history.png") as stage:
                drift_figures(stage, scenario, rec, result.metrics)
        w.finish(termination=result.metrics["termination"])


def plant_record(scenario: Scenario) -> dict:
    """The run's plant as plant.json: registered name, its [plant] fields, the vehicle it
    was built with and the seed (drift_testbed.viz.rerun.replay rebuilds it from this)."""
    return {"type": scenario.plant_name, "plant": dataclasses.asdict(scenario.plant),
            "vehicle": dataclasses.asdict(scenario.vehicle), "seed": scenario.seed}


def run_drift_scenario(scenario: Scenario, out: Path, progress=None,
                       observer: RunObserver | None = None, plots: bool = True) -> int:
    """`drift-testbed run` for kind = "drift": run, write, report; returns the exit code.
    The folder is locked for the whole run (one writer per folder)."""
    with lock_output_folder(out, "run"):
        result = run_drift(scenario, observer=observer, progress=progress)
        write_drift_outputs(out, scenario, result, plots=plots)
    m = result.metrics
    if result.interrupted:
        print(f"interrupted at t = {m['sim_duration_s']:.2f} s: the run up to then is in "
              f"{out} (termination: interrupted)", file=sys.stderr)
        return interrupt.exit_code()
    if progress is not None:
        progress.done()
    act, deact = m["activated_at_s"], m["deactivated_at_s"]
    hold = m["hold_sideslip_rms_error_rad"]
    qp = m["nmpc"]["qp_failures"] if m["nmpc"] else "-"
    print(f"{m['plant']}: {m['termination']}, activated at "
          f"{'never' if act is None else f'{act:.2f} s'}, deactivated at "
          f"{'never' if deact is None else f'{deact:.2f} s'}, activations "
          f"{m['activations']}, spun out {m['spun_out']}, "
          f"hold beta RMS error {'-' if hold is None else f'{hold:.4f} rad'}, "
          f"QP failures {qp}, real-time factor {m['real_time_factor']:.1f}")
    print(verdict_line(m["verdict"]))
    print(f"wrote {out}/metrics.json, timeseries.csv, states.npz, plant.json"
          + (" and plots" if plots else ""))
    code, reason = run_health(m)
    if reason:
        print(f"drift-testbed run: run failed: {reason}", file=sys.stderr)
    return code


def closed_loop_real_time_factor(scenario_name: str = "paper-drift") -> float:
    """The whole scenario (1 kHz plant + 100 Hz NMPC), no outputs written."""
    return run_drift(load(scenario_name)).metrics["real_time_factor"]
