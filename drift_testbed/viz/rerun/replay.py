"""A recording built from a finished run's files (timeseries.csv, states.npz,
metrics.json, plant.json).

It carries what a live recording carries: the run's own car (rebuilt from plant.json
with drift_testbed.plants.make_plant, posed from the qpos in states.npz), the NMPC's
plans and the wheel data (archived by drift_testbed.sim.archive at the scene rate).
Runs written before plant.json existed get the default build of states.npz's model_name;
runs without archived plans or wheel data get none.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from controller.errors import ConfigError
from controller.vehicle import VehicleParams
from drift_testbed.config import build
from drift_testbed.controllers.api import ControlOutput, mode_of_code
from drift_testbed.events import Event, EventKind, Level
from drift_testbed.plants import get_plant_spec, make_plant
from drift_testbed.plants.api import PlantCapabilities, WheelData
from drift_testbed.plants.mujoco.params import MujocoPlantParams
from drift_testbed.plants.mujoco.variants import build_model
from drift_testbed.run_folder import read_json_object, read_timeseries
from drift_testbed.sim.archive import WHEEL_FIELDS
from drift_testbed.sim.observer import RunInfo
from drift_testbed.viz.rerun.common import (
    DEFAULT_FLUSH_EVERY,
    DEFAULT_SCENE_EVERY,
    to_float,
)
from drift_testbed.viz.rerun.observer import RerunObserver
from drift_testbed.viz.rerun.sinks import open_recording


class _ReplayPlant:
    """Just enough of a plant for the observer: the run's compiled model posed from stored
    qpos, its stored wheel data, or nothing at all (a box car is drawn)."""

    def __init__(self, model=None, wheels: dict | None = None):
        self.mj_model = model
        self.capabilities = PlantCapabilities(mjcf_geometry=model is not None,
                                              wheel_data=wheels is not None)
        self._qpos = None
        self._wheels = wheels
        self._wheel_row = 0

    def qpos(self) -> np.ndarray:
        return self._qpos

    def wheel_data(self) -> WheelData:
        w, i = self._wheels, self._wheel_row
        return WheelData(names=tuple(str(n) for n in w["wheel_names"]),
                         axles=tuple(str(a) for a in w["wheel_axles"]),
                         **{f: np.asarray(w[f"wheel_{f}"][i], dtype=float if f != "in_contact"
                                          else bool) for f in WHEEL_FIELDS})

    def at_sample(self, k: int) -> None:
        """Point the wheel data at the last archived row at or before sample k."""
        if self._wheels is not None:
            samples = self._wheels["wheel_sample"]
            self._wheel_row = max(int(np.searchsorted(samples, k, side="right")) - 1, 0)


def _stored_event(e: dict) -> Event:
    """An event of metrics.json (kind and level stored since the typed outcomes)."""
    kinds = {k.value: k for k in EventKind}
    levels = {lv.value: lv for lv in Level}
    return Event(float(e["time_s"]), kinds.get(e.get("kind"), EventKind.ACTIVATED),
                 levels.get(e.get("level"), Level.INFO), str(e["text"]))


def replay(run_dir: str | Path, rrd_path: str | Path, scene_every: int = DEFAULT_SCENE_EVERY,
           flush_every: int = DEFAULT_FLUSH_EVERY) -> dict:
    """Build a recording from run_dir's timeseries.csv, states.npz, plant.json and
    metrics.json.

    Returns a summary {samples, scene_frames, has_car, car, plans, wheels, events}.
    """
    run_dir = Path(run_dir)
    columns = read_timeseries(run_dir, "replay")  # the run folder's one CSV reader
    samples = len(columns["time_s"])
    metrics = {}
    if (run_dir / "metrics.json").is_file():
        metrics = json.loads((run_dir / "metrics.json").read_text())
    npz: dict = {}
    if (run_dir / "states.npz").is_file():
        with np.load(run_dir / "states.npz") as f:
            npz = {k: np.array(f[k]) for k in f.files}
    qpos = npz.get("qpos")
    if qpos is not None and len(qpos) < samples:
        raise ConfigError(f"replay: states.npz has {len(qpos)} samples, timeseries.csv "
                          f"{samples}")
    model, car = None, "box"
    if qpos is not None:
        model, car = _run_model(run_dir, npz, qpos.shape[1])
    wheels = {k: v for k, v in npz.items() if k.startswith("wheel_")} or None
    if wheels is not None and not {"wheel_sample", "wheel_names"} <= set(wheels):
        wheels = None
    plant = _ReplayPlant(model, wheels)
    plans = _plans_by_sample(npz)
    rec = open_recording(record=rrd_path, recording_name=metrics.get("scenario"))
    obs = RerunObserver(rec, scene_every=scene_every, flush_every=flush_every,
                        slips=wheels is not None, record_path=rrd_path)
    obs.on_start(RunInfo(str(metrics.get("scenario", run_dir.name)), 0.01,
                         str(metrics.get("plant", ""))), plant)
    events = [_stored_event(e) for e in metrics.get("events", [])]
    for e in events:
        obs.on_event(e)
    for k in range(samples):
        row = {key: float(values[k]) for key, values in columns.items()}
        if qpos is not None:
            plant._qpos = qpos[k]
        plant.at_sample(k)
        code = to_float(row.get("mode"))
        mode = mode_of_code(code).value
        plan, plan_times = plans.get(k, (None, None))
        obs.on_step(row, plant, ControlOutput(0.0, 0.0, 0.0, 0.0, mode=mode, plan=plan,
                                              plan_times_s=plan_times))
    obs.on_result(metrics)
    obs.on_end()
    if obs.failed:
        raise ConfigError(f"replay: writing {rrd_path} failed: {obs.failed}")
    return {"samples": obs.samples, "scene_frames": obs.scene_frames,
            "has_car": qpos is not None, "car": car, "plans": len(plans),
            "wheels": wheels is not None, "events": len(events)}


def _plans_by_sample(npz: dict) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    if "plan" not in npz or "plan_sample" not in npz:
        return {}
    out = {}
    for k, plan, times in zip(npz["plan_sample"], npz["plan"], npz["plan_times_s"],
                              strict=True):
        keep = np.isfinite(times)  # plans are NaN-padded to the longest horizon
        out[int(k)] = (plan[keep].astype(float), times[keep].astype(float))
    return out


def _run_model(run_dir: Path, npz: dict, nq: int):
    """(compiled model, description) of the run's car: rebuilt from plant.json when the
    run wrote one, else the default build of states.npz's model_name."""
    record = run_dir / "plant.json"
    if record.is_file():
        model = _model_from_record(read_json_object(record, "replay", "plant record"), record)
        if model is not None:
            if model.nq != nq:
                raise ConfigError(f"replay: states.npz qpos has {nq} columns, the model of "
                                  f"{record} has nq = {model.nq}")
            return model, f"the run's car ({record.name})"
    if "model_name" not in npz:
        return None, "box"
    name = str(npz["model_name"])
    return _replay_model(name, nq), f"default build of {name}"


def _model_from_record(data: dict, where: Path):
    try:
        spec = get_plant_spec(data["type"])
        params = build(spec.params_class, data.get("plant", {}), f"{where}: plant")
        vehicle = build(VehicleParams, data.get("vehicle", {}), f"{where}: vehicle")
        plant = make_plant(data["type"], params, vehicle=vehicle, seed=int(data.get("seed", 0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"replay: {where}: cannot rebuild the plant: {exc}") from None
    return plant.mj_model if plant.capabilities.mjcf_geometry else None


def _replay_model(model_name: str, nq: int):
    try:
        model = build_model(model_name, MujocoPlantParams(model=model_name))
    except Exception as exc:
        raise ConfigError(f"replay: cannot build model {model_name!r}: {exc}") from None
    if model.nq != nq:
        raise ConfigError(f"replay: states.npz qpos has {nq} columns, model {model_name} has "
                          f"nq = {model.nq}")
    return model
