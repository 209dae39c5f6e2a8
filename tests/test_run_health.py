"""A run that failed says so: its files are written, one line says why, and the exit code
is the documented non-zero one (README "Exit codes"). Readers of run folders refuse a
broken folder in one line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from controller.errors import StateError
from drift_testbed import cli
from drift_testbed.plants import registry
from drift_testbed.plants.single_track import SingleTrackPlant
from drift_testbed.run_folder import record_folder

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"


def exit_code(args) -> int:
    try:
        return cli.main(args)
    except SystemExit as exc:
        return exc.code


class _StoppingPlant(SingleTrackPlant):
    """The nominal plant, whose simulation gives up after 3 ms."""

    label = "stopping"

    def step(self, n: int = 1) -> None:
        super().step(n)
        if self.time_s >= 0.003:
            raise StateError(f"stopping plant gave up at t = {self.time_s:.3f} s")


@pytest.fixture
def stopping_plant(monkeypatch):
    group = registry.plant_group()
    base = group.loaded["single-track"]
    stopping = dataclasses.replace(base, name="stopping", plant_class=_StoppingPlant)
    extended = dataclasses.replace(group, loaded={**group.loaded, "stopping": stopping})
    monkeypatch.setattr(registry, "plant_group", lambda: extended)


def test_a_plant_that_stops_fails_the_run_with_its_reason(stopping_plant, tmp_path, capsys):
    code = exit_code(["run", str(SHORT), "--plant", "stopping", "--out", str(tmp_path),
                      "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 3
    assert "run failed: plant stopped: stopping plant gave up at t = 0.010 s" in err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["termination"] == "plant_stopped" and m["events"][-1]["kind"] == "plant_stopped"
    assert (tmp_path / "timeseries.csv").is_file()


def test_a_run_whose_qps_all_fail_fails(tmp_path, capsys):
    # one interior-point iteration never reaches the tolerance: every QP fails
    code = exit_code(["run", str(SHORT), "--plant", "single-track", "--set",
                      "nmpc.qp_max_iterations=1", "--set", "duration_s=4.0", "--out",
                      str(tmp_path), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 4
    assert "run failed: the NMPC solved no QP successfully" in err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["nmpc"]["solves"] > 0 and m["nmpc"]["successful_solves"] == 0


def test_a_spin_out_is_a_result_not_a_failed_run(tmp_path, capsys):
    code = exit_code(["run", "no-assist", "--out", str(tmp_path), "--quiet"])
    assert code == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["termination"] == "spun_out" and m["spun_out"]
    # a spun-out run is drawn like any other (the other degenerate runs here skip figures)
    assert (tmp_path / "time_history.png").stat().st_size > 0


# --- broken run folders ---------------------------------------------------------------------

GOOD_CSV = ("time_s,speed_mps,sideslip_rad,yaw_rate_radps,applied_steer_rad,"
            "applied_throttle_pct,mode\n0,15,0,0,0,20,0\n0.01,15,0.01,0.1,0.5,20,0\n")


BROKEN_TIMESERIES = [
    ({}, "timeseries.csv not found"),
    ({"timeseries.csv": b"\xff\xfe\x00\x00garbage"}, "not a readable CSV"),
    ({"timeseries.csv": b"time_s,speed_mps\n"}, "no samples"),
    ({"timeseries.csv": b"speed_mps\n1\n2\n"}, "no time_s"),
    ({"timeseries.csv": GOOD_CSV.encode() + b"0.02,1\n"}, "line 4 has 2 fields"),
    ({"timeseries.csv": GOOD_CSV.replace("15,0.01", "fast,0.01").encode()}, "is not a number"),
    ({"timeseries.csv": GOOD_CSV.replace("0.01,15", "0,15").encode()}, "increasing"),
]
BROKEN_OTHERS = [
    ({"timeseries.csv": GOOD_CSV.encode(), "metrics.json": b"{not json"}, "not valid JSON"),
    ({"timeseries.csv": GOOD_CSV.encode(), "metrics.json": b"[1, 2]"}, "expected a JSON object"),
    ({"timeseries.csv": GOOD_CSV.encode(), "metrics.json": b'{"events": [5]}'}, "events"),
    ({"timeseries.csv": GOOD_CSV.encode(), "states.npz": b"PK\x03\x04broken"},
     "not a readable states file"),
]
CASES = ([("replay", *c) for c in BROKEN_TIMESERIES + BROKEN_OTHERS]
         + [("phase-plane", *c) for c in BROKEN_TIMESERIES])


@pytest.mark.parametrize("command, files, message", CASES)
def test_broken_run_folders_are_refused_in_one_line(tmp_path, capsys, command, files, message):
    # each folder complete by its record (the files are what a writer left), so the
    # readers' content checks are what refuses it
    run = tmp_path / "run"
    run.mkdir()
    for name, blob in files.items():
        (run / name).write_bytes(blob)
    record_folder(run, "drift")
    args = (["replay", str(run), "--record", str(tmp_path / "x.rrd")] if command == "replay"
            else ["phase-plane", "--from", str(run), "--at", "0.01", "--out",
                  str(tmp_path / "p.png")])
    assert exit_code(args) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "p.png").exists()


def test_phase_plane_from_a_good_folder_writes_where_it_says(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "timeseries.csv").write_text(GOOD_CSV)
    record_folder(run, "drift")
    out = tmp_path / "figs"
    out.mkdir()
    assert exit_code(["phase-plane", "--from", str(run), "--at", "0.01", "--out",
                      str(out)]) == 0
    assert f"wrote {out / 'phase_plane.png'}" in capsys.readouterr().out
    assert (out / "phase_plane.png").is_file()
    assert np.array([p.name for p in out.iterdir()]).tolist() == ["phase_plane.png"]


SPIN_SCENARIO = """\
name = "full-lock-step"
kind = "drift"
duration_s = 3.0
initial_speed_mps = 20
[plant]
type = "single-track"
[driver]
steer_time_s = [0.0, 0.5]
steer_wheel_rad = [0.0, 9.42]
throttle_time_s = [0.0]
throttle_pct = [100.0]
"""


def _metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def test_a_spinning_car_is_a_result_not_bad_input(tmp_path, capsys):
    # the supervisor's references start from the measured beta: past pi/2 there is no
    # drift equilibrium, which once ended the run as "bad input" with nothing written.
    # The paper's structure cannot catch a full-lock step (the assisted default does:
    # measured, it completes): the car spins with the controller active, deterministically
    path = tmp_path / "spin.toml"
    path.write_text(SPIN_SCENARIO)
    rc = cli.main(["run", str(path), "--controller", "paper", "--out",
                   str(tmp_path / "out"), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert _metrics(tmp_path / "out")["termination"] == "spun_out"
    assert (tmp_path / "out" / "timeseries.csv").is_file()


def test_sensor_noise_does_not_make_a_straight_car_spin(tmp_path, capsys):
    # 0.3 rad of sideslip noise on a car driving straight: the measurement crosses the
    # 1 rad spin limit now and then, the car does not
    rc = cli.main(["run", str(DATA / "short-drift.toml"), "--plant", "single-track",
                   "--controller", "driver", "--out", str(tmp_path), "--quiet", "--no-plots",
                   "--set", "duration_s=4", "--set", "plant.noise_sideslip_rad=0.3",
                   "--set", "driver.steer_time_s=[0.0]", "--set", "driver.steer_wheel_rad=[0.0]"])
    assert rc == 0, capsys.readouterr().err
    m = _metrics(tmp_path)
    assert m["termination"] == "completed" and not m["spun_out"]
    assert m["max_abs_sideslip_rad"] < 0.05  # the true sideslip of a straight car
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"true_speed_mps", "true_sideslip_rad"} <= set(header)
