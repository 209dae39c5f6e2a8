"""Rerun recordings: written by a real run, read back with rerun's own reader; the default
blueprint checked against the recordings it is sent with."""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.controllers.api import ControlOutput
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.mujoco.plant import MujocoPlant
from drift_testbed.run_folder import record_folder
from drift_testbed.sim.loop import LOOP_COLUMNS
from drift_testbed.sim.observer import RunInfo
from drift_testbed.viz.rerun import common as rerun_common
from drift_testbed.viz.rerun import observer as rerun_log
from drift_testbed.viz.rerun import sinks as rerun_sinks
from drift_testbed.viz.rerun.blueprint import blueprint, tracked_entities, views
from drift_testbed.viz.rerun.reader import read_rrd

# one xdist worker for the module: its module-scoped fixtures (the recorded run) are
# built once, not once per worker
pytestmark = pytest.mark.xdist_group("rerun-log")

# activation happens at 5 s in paper-drift: 6 s gives driver and active samples
RUN_S = 6.0
SCENE_EVERY = rerun_common.DEFAULT_SCENE_EVERY
BODIES = ["chassis", "fl_wheel", "fr_wheel", "rl_wheel", "rr_wheel"]
# archetypes a 3D view can frame and follow (an entity with only a Transform3D is not
# followed by the viewer's tracking camera)
GEOMETRY = ("Boxes3D", "Mesh3D", "Cylinders3D", "Ellipsoids3D", "Capsules3D", "Points3D",
            "LineStrips3D", "Arrows3D", "Pinhole")


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows])
            for k in rows[0]}


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    rrd = out / "run.rrd"
    code = cli.main(["run", "paper-drift", "--out", str(out), "--record", str(rrd), "--quiet",
                     "--no-plots", "--set", f"duration_s={RUN_S}"])
    assert code == 0
    return out, _read_csv(out / "timeseries.csv"), read_rrd(rrd)


def test_recording_has_the_documented_entities(recorded_run):
    _, _, rec = recorded_run
    dense = {s.path for s in rerun_common.SERIES if not s.sparse}
    expected = dense | {f"world/car/{b}" for b in BODIES} | {
        "world", "world/ground", "world/car_state/velocity", "world/car_state/heading",
        "world/nmpc/predicted_path", "world/cog_trail/recent", "world/cog_trail/chunk_0000",
        "world/car_top/tyres", rerun_common.CHASE_CAMERA, rerun_common.TOP_CAMERA,
        "phase_plane/beta_r", "phase_plane/beta_r/state", "phase_plane/beta_r/equilibrium",
        "phase_plane/beta_r/trajectory/recent", "phase_plane/beta_r/grid",
        "phase_plane/beta_r/ticks", "phase_plane/beta_r/activation_threshold", "events",
        rerun_common.EVENT_LIST,
    } | {f"timeseries/wheel_load/{c}" for c in rerun_common.CORNERS}
    assert expected <= rec.entity_paths
    # geometry comes from the compiled model: the MJCF's visual geoms, not collision ones
    assert "world/car/chassis/body_lower" in rec.entity_paths
    assert "world/car/fl_wheel/fl_tyre_visual" in rec.entity_paths
    assert not any("collision" in p or p.endswith("_tyre") for p in rec.entity_paths)
    _, half = rec.rows("world/car/chassis/body_lower", "Boxes3D:half_sizes")
    np.testing.assert_allclose(half[0][0], [2.35, 0.9, 0.35], rtol=1e-6)
    _, lengths = rec.rows("world/car/rl_wheel/rl_tyre_visual", "Cylinders3D:lengths")
    assert lengths[0][0] == pytest.approx(0.22, rel=1e-6)


def test_time_series_match_timeseries_csv(recorded_run):
    _, ts, rec = recorded_run
    n = len(ts["time_s"])
    assert n == round(RUN_S / 0.01)
    for s in rerun_common.SERIES:
        expected = s.values(ts[s.key])
        if s.sparse:
            # only the failures are logged: nothing at all in a run without any
            failed = np.isfinite(expected) & (expected != 0)
            if not failed.any():
                assert "Scalars:scalars" not in "".join(rec.columns(s.path)), s.path
                continue
            t, v = rec.scalars(s.path)
            np.testing.assert_allclose(t, ts["time_s"][failed], atol=1e-9)
            continue
        t, v = rec.scalars(s.path)
        assert len(t) == n, s.path
        np.testing.assert_allclose(t, ts["time_s"], atol=1e-9, err_msg=s.path)
        # the csv keeps 9 significant digits: rtol 1e-7, and for log10 of a csv value
        # (the NMPC cost near 1) an absolute 0.434 * 5e-9 ~ 2.2e-9 on a value near zero
        np.testing.assert_allclose(v, expected, rtol=1e-7, atol=5e-9, equal_nan=True,
                                   err_msg=s.path)
    # the run did activate, so the NMPC series are not all empty
    assert np.isfinite(ts["solve_time_ms"]).any() and not np.isfinite(ts["solve_time_ms"]).all()


def test_scene_is_sampled_every_fourth_sample_and_follows_qpos(recorded_run):
    out, ts, rec = recorded_run
    n = len(ts["time_s"])
    frames = math.ceil(n / SCENE_EVERY)
    scene_t = ts["time_s"][::SCENE_EVERY]
    for body in BODIES:
        t, _ = rec.rows(f"world/car/{body}", "Transform3D:translation")
        assert len(t) == frames, body
        np.testing.assert_allclose(t, scene_t, atol=1e-9)
    qpos = np.load(out / "states.npz")["qpos"][::SCENE_EVERY]
    _, trans = rec.rows("world/car/chassis", "Transform3D:translation")
    _, quat = rec.rows("world/car/chassis", "Transform3D:quaternion")
    # the chassis carries the free joint: its pose is qpos[0:7], quaternion w-first there
    np.testing.assert_allclose(np.array(trans).reshape(-1, 3), qpos[:, :3], atol=1e-4)
    np.testing.assert_allclose(np.array(quat).reshape(-1, 4), qpos[:, [4, 5, 6, 3]], atol=1e-5)
    for group, _field, _unit in rerun_common.SLIP_SERIES:
        t, _ = rec.scalars(f"{group}/rl")
        assert len(t) == frames
    loads = np.column_stack([rec.scalars(f"timeseries/wheel_load/{c}")[1]
                             for c in rerun_common.CORNERS])
    # four tyres carry the whole car (1937 kg) on average
    assert np.median(loads.sum(axis=1)) == pytest.approx(1937 * 9.81, rel=0.05)


def test_predicted_path_only_while_the_nmpc_plans(recorded_run):
    _, ts, rec = recorded_run
    t, strips = rec.rows("world/nmpc/predicted_path", "LineStrips3D:strips")
    planned = np.isfinite(ts["solve_time_ms"][::SCENE_EVERY])
    assert [len(s) for s in strips] == [int(p) for p in planned]
    first = np.flatnonzero(planned)[0]
    path = np.array(strips[first][0])
    k = first * SCENE_EVERY
    # it starts at the CoG and runs over the whole horizon
    np.testing.assert_allclose(path[0, :2], [ts["x_m"][k], ts["y_m"][k]], atol=1e-3)
    assert len(path) > 10 and np.linalg.norm(path[-1, :2] - path[0, :2]) > 5.0


def test_events_are_text_log_entries(recorded_run):
    _, ts, rec = recorded_run
    t, text = rec.rows("events", "TextLog:text")
    assert any(s[0].startswith("activated") for s in text)
    on = ts["time_s"][np.flatnonzero(ts["active"] == 1)[0]]
    assert t[[s[0].startswith("activated") for s in text].index(True)] == pytest.approx(on)
    assert text[0][0] == "run started: paper-drift on mujoco:rwd_car" and t[0] == 0.0
    # the same events as one markdown list, re-logged at each event (it wraps long lines)
    t_doc, docs = rec.rows(rerun_common.EVENT_LIST, "TextDocument:text")
    assert len(docs) == len(text) and docs[-1][0].count("\n- ") == len(text) - 1
    assert "activated: V\\_ref" in docs[-1][0]


def _rrd_print(path, *args) -> str:
    res = subprocess.run(["rerun", "rrd", "print", *args, str(path)], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _chunks_per_entity(path) -> dict[str, int]:
    res = subprocess.run(["rerun", "rrd", "stats", str(path)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    out = {}
    for line in res.stdout.splitlines():
        name, _, count = line.rpartition(": ")
        if name.startswith("/") and count.strip().replace("\u202f", "").replace(" ", "").isdigit():
            out[name] = int(count.replace(" ", "").replace("\u202f", ""))
    return out


@pytest.mark.skipif(shutil.which("rerun") is None, reason="rerun CLI not on PATH")
def test_rerun_verifies_the_file_and_finds_the_blueprint(recorded_run):
    out, _, _ = recorded_run
    res = subprocess.run(["rerun", "rrd", "verify", str(out / "run.rrd")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    # the default blueprint travels in the file, with every view of blueprint()
    text = _rrd_print(out / "run.rrd")
    lines = [ln for ln in text.splitlines()
             if "/view/" in ln and "ViewBlueprint:class_identifier" in ln]
    assert len(lines) == len(views(blueprint(rerun_common.CORNERS))) and " /viewport " in text
    assert "EyeControls3D:tracking_entity" in text


@pytest.mark.skipif(shutil.which("rerun") is None, reason="rerun CLI not on PATH")
def test_recording_is_compacted_when_written(recorded_run):
    out, ts, _ = recorded_run
    chunks = _chunks_per_entity(out / "run.rrd")
    # streamed to a file, a series arrives in one chunk per flush (500 samples) plus its
    # static style; compacted by `rerun rrd optimize` when the file is closed, the
    # samples are one chunk
    assert len(ts["time_s"]) > rerun_common.FILE_FLUSH_EVERY
    assert chunks["/timeseries/speed/V"] == 2
    assert chunks["/world/car/chassis"] == 1


def test_compaction_keeps_the_recording_and_makes_it_smaller(tmp_path):
    obs = rerun_log.make_observer(record=tmp_path / "c.rrd", flush_every=10)
    _scripted(obs, seconds=1.0)
    assert obs.failed is None and obs.compaction["error"] is None
    assert obs.compaction["after"] < obs.compaction["before"]
    assert not list(tmp_path.glob("*.optimizing"))
    rec = read_rrd(tmp_path / "c.rrd")
    assert len(rec.scalars("timeseries/speed/V")[0]) == 100


def test_failed_compaction_keeps_the_streamed_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rerun_sinks, "rerun_cli", lambda: ["false"])
    obs = rerun_log.make_observer(record=tmp_path / "c.rrd")
    _scripted(obs, seconds=0.2)
    assert obs.compaction["error"] and obs.compaction["after"] is None
    assert "left uncompacted" in capsys.readouterr().err
    assert len(read_rrd(tmp_path / "c.rrd").scalars("timeseries/speed/V")[0]) == 20


def _check_blueprint(rec, wheels):
    """Every tracked entity has geometry (or is a camera) and every view shows something
    that the recording has."""
    bp = blueprint(wheels)
    tracked = tracked_entities(bp)
    assert tracked
    for path in tracked:
        comps = rec.columns(path)
        assert any(c.split(":", 1)[1].startswith(GEOMETRY) for c in comps), (path, comps)
    for view in views(bp):
        origin = str(view.origin).strip("/")
        assert any(p == origin or p.startswith(origin + "/") for p in rec.entity_paths), origin


def test_blueprint_matches_a_fresh_mujoco_recording(recorded_run):
    _, _, rec = recorded_run
    _check_blueprint(rec, rerun_common.CORNERS)
    # the cameras follow the car: the chase camera behind and above it, the top one above
    t, cam = rec.rows(rerun_common.CHASE_CAMERA, "Transform3D:translation")
    _, car = rec.rows("world/car/chassis", "Transform3D:translation")
    cam, car = np.array(cam).reshape(-1, 3), np.array(car).reshape(-1, 3)
    gap = np.linalg.norm(cam[:, :2] - car[:, :2], axis=1)
    np.testing.assert_allclose(gap, rerun_common.CHASE_BACK_M, rtol=0.05)
    assert (cam[:, 2] > car[:, 2] + 2.0).all()
    _, top = rec.rows(rerun_common.TOP_CAMERA, "Transform3D:translation")
    np.testing.assert_allclose(np.array(top).reshape(-1, 3)[:, :2], car[:, :2], atol=0.05)


def test_blueprint_matches_single_track_and_convergence_recordings(tmp_path):
    rrd = tmp_path / "nc.rrd"
    assert cli.main(["run", "nominal-convergence", "--out", str(tmp_path / "nc"), "--quiet",
                     "--no-plots", "--record", str(rrd), "--set", "duration_s=0.4"]) == 0
    files = sorted(tmp_path.glob("nc-*.rrd"))
    assert len(files) >= 2
    rec = read_rrd(files[0])
    _check_blueprint(rec, ("front", "rear"))
    assert "world/car/chassis/body" in rec.entity_paths  # the box car


def test_replay_rebuilds_the_recording(recorded_run, tmp_path, capsys):
    out, ts, live = recorded_run
    rrd = tmp_path / "replay.rrd"
    assert cli.main(["replay", str(out), "--record", str(rrd)]) == 0
    printed = capsys.readouterr().out
    assert f"{len(ts['time_s'])} samples" in printed and "the run's car (plant.json)" in printed
    rep = read_rrd(rrd)
    for s in rerun_common.SERIES:
        if s.sparse:
            continue
        # from the csv (9 significant digits), so equal to it, not to the live floats
        np.testing.assert_array_equal(rep.scalars(s.path)[1], s.values(ts[s.key]),
                                      err_msg=s.path)
        np.testing.assert_allclose(rep.scalars(s.path)[1], live.scalars(s.path)[1], rtol=1e-7,
                                   atol=5e-9, equal_nan=True, err_msg=s.path)
    _, live_pose = live.rows("world/car/fr_wheel", "Transform3D:quaternion")
    _, rep_pose = rep.rows("world/car/fr_wheel", "Transform3D:quaternion")
    # the wheel (steer and spin) is posed from qpos alone, as in the live run
    np.testing.assert_allclose(np.array(rep_pose), np.array(live_pose), atol=1e-5)
    # the plans and the wheel data come from states.npz: the same as live (float32 there)
    _, live_plan = live.rows("world/nmpc/predicted_path", "LineStrips3D:strips")
    _, rep_plan = rep.rows("world/nmpc/predicted_path", "LineStrips3D:strips")
    assert [len(p) for p in rep_plan] == [len(p) for p in live_plan]
    assert sum(len(p) for p in rep_plan) > 0
    for a, b in zip(live_plan, rep_plan, strict=True):
        if a:
            np.testing.assert_allclose(np.array(b[0]), np.array(a[0]), atol=2e-3)
    for group, _field, _unit in rerun_common.SLIP_SERIES:
        for c in rerun_common.CORNERS:
            np.testing.assert_allclose(rep.scalars(f"{group}/{c}")[1],
                                       live.scalars(f"{group}/{c}")[1], rtol=1e-5, atol=1e-6)
    _, text = rep.rows("events", "TextLog:text")
    assert any(s[0].startswith("activated") for s in text)
    _check_blueprint(rep, rerun_common.CORNERS)


def test_replay_of_a_run_without_archive_or_plant_record(recorded_run, tmp_path, capsys):
    # what runs written before the archive look like: qpos and model_name only
    out, ts, _ = recorded_run
    old = tmp_path / "old"
    old.mkdir()
    for name in ("timeseries.csv", "metrics.json"):
        shutil.copy(out / name, old / name)
    with np.load(out / "states.npz") as npz:
        np.savez(old / "states.npz", qpos=npz["qpos"], model_name=npz["model_name"])
    record_folder(old, "drift")  # complete as it is
    assert cli.main(["replay", str(old), "--record", str(tmp_path / "old.rrd")]) == 0
    assert "default build of rwd_car" in capsys.readouterr().out
    rep = read_rrd(tmp_path / "old.rrd")
    assert "world/car/chassis/body_lower" in rep.entity_paths
    assert not any(p.startswith("timeseries/wheel_") for p in rep.entity_paths)


def test_replay_of_a_folder_without_a_run_is_one_line(tmp_path, capsys):
    assert cli.main(["replay", str(tmp_path), "--record", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "incomplete run folder: no complete.json" in err and "timeseries.csv" in err
    assert err.count("\n") == 1


# --- without a closed loop: scripted inputs on the plant ---------------------------------------

def _scripted(observer, seconds=1.0, plant=None):
    """Steps the plant with a steering sine at 100 Hz and reports like drift_run does."""
    plant = plant or MujocoPlant()
    plant.reset(PlanarState(speed_mps=15.0))
    if observer is not None:
        observer.on_start(RunInfo("scripted", 0.01), plant)
    for k in range(round(seconds / 0.01)):
        t = k * 0.01
        steer = 0.05 * math.sin(math.pi * t)
        row = dict.fromkeys(LOOP_COLUMNS, math.nan)
        row.update(time_s=t, speed_mps=plant.speed_mps(), sideslip_rad=plant.sideslip_rad(),
                   yaw_rate_radps=plant.yaw_rate_radps(), mode=0.0, active=0.0,
                   x_m=plant.position_m()[0], y_m=plant.position_m()[1],
                   heading_rad=plant.heading_rad())
        if observer is not None:
            observer.on_step(row, plant, ControlOutput(0.0, 0.0, 0.0, 0.0))
        plant.apply(steer, 30.0)
        plant.step(10)
    if observer is not None:
        observer.on_end()
    if not plant.capabilities.mjcf_geometry:
        return plant
    return np.array(plant.data.qpos), np.array(plant.data.qvel)


def test_observer_does_not_change_the_run(tmp_path):
    # wheel slips need mj_forward; done on the plant's own MjData it would change the
    # actuator velocity the motor map reads on the next step
    plain = _scripted(None)
    obs = rerun_log.make_observer(record=tmp_path / "s.rrd", scene_every=1)
    logged = _scripted(obs)
    assert obs.failed is None and obs.scene_frames == 100
    np.testing.assert_array_equal(plain[0], logged[0])
    np.testing.assert_array_equal(plain[1], logged[1])


def test_single_track_plant_gets_a_box_car(tmp_path):
    from drift_testbed.plants.single_track import SingleTrackPlant

    obs = rerun_log.make_observer(record=tmp_path / "st.rrd")
    plant = _scripted(obs, seconds=0.5, plant=SingleTrackPlant())
    assert obs.failed is None
    rec = read_rrd(tmp_path / "st.rrd")
    _, trans = rec.rows("world/car/chassis", "Transform3D:translation")
    assert len(trans) == math.ceil(50 / SCENE_EVERY)
    assert "world/car/chassis/body" in rec.entity_paths
    # the last logged pose is where the plant was at the last scene frame
    assert trans[-1][0][0] == pytest.approx(plant.position_m()[0], abs=15.0 * 0.05)
    # its wheel data are the two axles of the single-track model
    loads = {p for p in rec.entity_paths if p.startswith("timeseries/wheel_load/")}
    assert loads == {"timeseries/wheel_load/front", "timeseries/wheel_load/rear"}


def test_no_mode_means_no_observer():
    assert rerun_common.rerun_available()
    assert rerun_log.make_observer() is None
    assert rerun_log.make_observer(record=None, spawn=False, connect=None) is None


def test_rerun_missing_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    with pytest.raises(ConfigError, match=r"needs rerun-sdk \(pip install"):
        rerun_log.make_observer(record=tmp_path / "x.rrd")
    assert not rerun_common.rerun_available()


def test_rerun_failing_to_start_is_a_clear_error(monkeypatch, tmp_path):
    import rerun

    def broken(*args, **kwargs):
        raise RuntimeError("sink exploded")

    monkeypatch.setattr(rerun, "FileSink", broken)
    with pytest.raises(ConfigError, match="rerun could not start: RuntimeError: sink exploded"):
        rerun_log.make_observer(record=tmp_path / "x.rrd")
    with pytest.raises(ConfigError, match="does not exist"):
        rerun_log.make_observer(record=tmp_path / "missing" / "x.rrd")
    # port 9 (discard) is closed here: nothing listens, so nothing would be shown
    with pytest.raises(ConfigError, match="no Rerun viewer reachable"):
        rerun_log.make_observer(connect="rerun+http://127.0.0.1:9/proxy")


def test_viewer_that_does_not_come_up_is_a_clear_error(monkeypatch, tmp_path):
    import rerun

    # what happens without a display: the viewer process exits, nothing binds the port
    monkeypatch.setattr(rerun.RecordingStream, "spawn", lambda self, **kwargs: None)
    monkeypatch.setattr(rerun_sinks, "SPAWN_PORT", 9)
    with pytest.raises(ConfigError, match=r"spawned Rerun viewer did not start \(no display\?\)"):
        rerun_log.make_observer(record=tmp_path / "x.rrd", spawn=True)


def test_failure_while_logging_stops_logging_not_the_run(tmp_path, capsys):
    obs = rerun_log.make_observer(record=tmp_path / "s.rrd", flush_every=10)

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    obs.rec.send_columns = broken
    qpos, _ = _scripted(obs, seconds=0.5)
    assert np.isfinite(qpos).all()
    assert obs.failed == "RuntimeError: disk full"
    err = capsys.readouterr().err
    assert err.count("rerun: logging stopped after an error: RuntimeError: disk full") == 1


def test_run_without_rerun_still_writes_its_outputs(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)
    # no-assist: the supervisor is off, so no NMPC build; the outputs are the same files
    code = cli.main(["run", "no-assist", "--out", str(tmp_path), "--record",
                     str(tmp_path / "run.rrd"), "--quiet", "--set", "duration_s=0.5"])
    assert code == 0
    assert "Rerun logging disabled" in capsys.readouterr().err
    assert not (tmp_path / "run.rrd").exists()
    for name in ("timeseries.csv", "metrics.json", "states.npz"):
        assert (tmp_path / name).is_file(), name


def test_a_viewer_that_fails_leaves_no_empty_recording(tmp_path, capsys):
    rc = cli.main(["run", "no-assist", "--plant", "single-track", "--out", str(tmp_path / "o"),
                   "--quiet", "--no-plots", "--set", "duration_s=0.3", "--connect", "notaurl",
                   "--record", str(tmp_path / "b.rrd")])
    assert rc == 0 and "Rerun logging disabled" in capsys.readouterr().err
    assert not (tmp_path / "b.rrd").exists()
