"""`drift-testbed drive`: a real-time drive on the one closed loop, saved as a scenario.

A drive is a drift run whose driver is a LiveDriver (drift_testbed.drivers.live):
the base scenario gives plant, controller, settings and start; the person (or a
script) gives the wheel and pedal. Observers show it (MuJoCo viewer, Rerun live)
and record the inputs; at the end the run folder gets the usual outputs
(timeseries.csv, metrics.json with a "drive" section of real-time counts, states.npz,
plots) and drive.toml, the base scenario with the recorded inputs as "hold"
tables, which `drift-testbed run` replays sample for sample.
"""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed import scenario as scenario_mod
from drift_testbed.config import apply_overrides, parse_toml
from drift_testbed.controllers.registry import build_controller
from drift_testbed.drivers.live import (
    KEY_HELP,
    DriveEnded,
    InputSource,
    KeyboardInput,
    LiveDriver,
    Pacer,
    PacingSettings,
    ScriptInput,
    read_script,
)
from drift_testbed.drivers.gamepad import GamepadInput
from drift_testbed.drivers.viewer import ViewerObserver, check_display
from drift_testbed.drivers.recording import InputRecorder, dump_toml, recorded_scenario
from drift_testbed.events import Termination
from drift_testbed.runs.drift import DriftResult, score_run, write_drift_outputs
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.plants.api import PlanarState
from drift_testbed.sim.loop import run_closed_loop
from drift_testbed.sim.observer import ObserverGroup, RunInfo

# A live drive without --duration runs until the window is closed (or the recording is
# full), at most this long; runs are preallocated for their whole duration.
DEFAULT_LIVE_DURATION_S = 600.0
RECORDED_FILE = "drive.toml"


@dataclasses.dataclass(frozen=True)
class InputSpec:
    kind: str  # keyboard | gamepad | script
    path: Path | None = None

    @property
    def label(self) -> str:
        return f"script:{self.path}" if self.kind == "script" else self.kind


def parse_input(text: str) -> InputSpec:
    if text in ("keyboard", "gamepad"):
        return InputSpec(text)
    if text.startswith("script:") and len(text) > len("script:"):
        return InputSpec("script", Path(text[len("script:"):]))
    raise ConfigError(f"--input {text!r}: use keyboard, gamepad or script:FILE")


@dataclasses.dataclass
class DriveOutcome:
    out: Path
    recorded_path: Path
    metrics: dict
    ended_by: str | None
    termination: Termination


def base_scenario_data(name_or_path: str, overrides: list[str], plant: str | None,
                       controller: str | None, notes: list[str]) -> tuple[dict, str]:
    """The base scenario as a dict (after --plant, --controller, --set) and its source."""
    path = scenario_mod.resolve(name_or_path)
    data = scenario_mod.read_scenario_file(path)
    if plant is not None:
        data, dropped = scenario_mod.switch_plant(data, plant)
        if dropped:
            notes.append(scenario_mod.switch_note(plant, dropped))
    if controller is not None:
        data = {**data, "controller": controller}
    return apply_overrides(data, overrides), str(path)


def recorded_name(base_name: str) -> str:
    return f"{base_name[:94]}-drive"


def drive(data: dict, source_name: str, spec: InputSpec, out: Path, *,
          headless: bool, duration_s: float | None, pacing: PacingSettings,
          source: InputSource | None = None, rerun_observer=None, sync_every: int = 2,
          plots: bool = True, progress=None) -> DriveOutcome:
    """Run one drive and write its folder (see the module docstring)."""
    script = read_script(spec.path) if spec.kind == "script" else None
    if duration_s is None:
        if script is not None:
            if script.end_s <= 0:
                raise ConfigError(f"{spec.path}: the script ends at 0 s: give --duration")
            duration_s = script.end_s
        else:
            duration_s = DEFAULT_LIVE_DURATION_S
    data = {**data, "duration_s": float(duration_s)}
    sc = scenario_mod.scenario_from_dict(data, source_name)
    if sc.kind != "drift":
        raise ConfigError(f"{source_name}: drive needs a scenario of kind 'drift', got "
                          f"{sc.kind!r}")
    if source is None:
        source = _make_source(spec, script)
    if isinstance(source, KeyboardInput):
        # start from the scenario's initial wheel and pedal (e.g. cruising at 20 %)
        source.set_initial(sc.driver.steer(0.0), sc.driver.throttle(0.0))
    if not headless:
        check_display()
    # the folder is taken (and made) once the drive can start: one writer per folder
    with lock_output_folder(out, "drive"):
        return _drive(data, sc, source_name, spec, out, headless=headless, source=source,
                      rerun_observer=rerun_observer, sync_every=sync_every, plots=plots,
                      pacing=pacing, progress=progress)


def _drive(data: dict, sc, source_name: str, spec: InputSpec, out: Path, *,
           headless: bool, source, rerun_observer, sync_every: int, plots: bool,
           pacing: PacingSettings, progress) -> DriveOutcome:
    viewer = None
    plant = sc.build_plant()
    plant.reset(PlanarState(speed_mps=sc.initial_speed_mps))
    controller = build_controller(sc)
    ts = controller.sample_time_s
    pacer = Pacer(ts, pacing)
    base_bytes = len(dump_toml({k: v for k, v in data.items() if k != "driver"}))
    recorder = InputRecorder(ts, base_bytes)
    checks = [lambda: "recording full (a scenario file's limits)" if recorder.full else None]
    if not headless:
        viewer = ViewerObserver(
            key_callback=source.press if isinstance(source, KeyboardInput) else None,
            sync_every=sync_every, status=lambda: _status(pacer),
            help_text=KEY_HELP if isinstance(source, KeyboardInput) else "")
        checks.append(viewer.window_closed)
    driver = LiveDriver(source, ts, pacer, stop_checks=checks)
    info = RunInfo(sc.name, ts, plant.label, sc.controller)
    observer = ObserverGroup(recorder, viewer, rerun_observer)
    source.start()
    try:
        # scored after the run, on the recorded scenario (its driver tables are the drive)
        loop = run_closed_loop(plant, controller, sc.duration_s, task=sc.task, driver=driver,
                               observer=observer, info=info, progress=progress)
    finally:
        pacer.finish()
        source.close()
    if recorder.samples == 0:
        raise ConfigError("the drive ended before its first sample: nothing to save")
    recorded = recorded_scenario(data, recorder, recorded_name(sc.name))
    recorded_path = out / RECORDED_FILE
    header = (f"Recorded by `drift-testbed drive` ({spec.label}) on "
              f"{datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}\n"
              f"from {source_name}: {recorder.samples} samples, {loop.termination.value}"
              f"{f' ({driver.ended_by})' if driver.ended_by else ''}.\n"
              f"Replay, sample for sample: drift-testbed run {recorded_path}")
    recorded_text = dump_toml(recorded, header)
    # the file to write must load (it is the drive's record): the same text, parsed as
    # scenario.load would read it from the file
    rec_sc = scenario_mod.scenario_from_dict(
        parse_toml(recorded_text, str(recorded_path)), str(recorded_path))
    metrics = score_run(rec_sc, loop, plant)
    metrics["drive"] = {"input": spec.label, "ended_by": driver.ended_by,
                        "base_scenario": source_name, "recorded_scenario": RECORDED_FILE,
                        "viewer": not headless,
                        "viewer_frames": viewer.frames if viewer is not None else 0,
                        "realtime": pacer.report()}
    result = DriftResult(loop.recorder, metrics, loop.termination, loop.qpos)
    write_drift_outputs(out, rec_sc, result, plots=plots,
                        extra_files={RECORDED_FILE: recorded_text.encode("utf-8")})
    return DriveOutcome(out, recorded_path, metrics, driver.ended_by, loop.termination)


def _make_source(spec: InputSpec, script) -> InputSource:
    if spec.kind == "script":
        return ScriptInput(script)
    if spec.kind == "gamepad":
        return GamepadInput()
    return KeyboardInput()


def _status(pacer: Pacer) -> list[tuple[str, str]]:
    n = len(pacer.lateness_s)
    if not pacer.paced or not n:
        return []
    return [("late samples", f"{pacer.late} of {n} ({100 * pacer.late / n:.1f} %)")]


__all__ = ["DriveEnded", "DriveOutcome", "InputSpec", "ObserverGroup", "base_scenario_data",
           "drive", "parse_input"]
