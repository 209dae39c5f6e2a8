"""Inputs found by a hostile-input pass over the command line (session of 2026-12-21):
each used to end in a traceback, a lost run, a silent success or a misleading result.
Each test states what a user gets instead."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.commands.args import output_file, output_folder
from drift_testbed.commands.plant_check import _speeds
from drift_testbed.config import build, parse_toml
from drift_testbed.controllers.assisted import _EquilibriumCache
from drift_testbed.plants import get_plant_spec
from drift_testbed.run_folder import record_folder
from drift_testbed.scenario import read_scenario_file, scenario_from_dict, switch_plant
from drift_testbed.sweep.plan import Vary, expand_all

DATA = Path(__file__).parent / "data"
LINUX_PROC = sys.platform.startswith("linux") and Path("/proc/self").exists()

# A full-lock step at 20 m/s with full throttle: the car spins within a second.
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


@pytest.mark.parametrize("controller", ["assisted", "paper"])
def test_a_spinning_car_is_a_result_not_bad_input(tmp_path, capsys, controller):
    # the supervisor's references start from the measured beta: past pi/2 there is no
    # drift equilibrium, which once ended the run as "bad input" with nothing written
    path = tmp_path / "spin.toml"
    path.write_text(SPIN_SCENARIO)
    rc = cli.main(["run", str(path), "--controller", controller, "--out",
                   str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc in (0, 4), err  # a result (spin or completed) or a controller abort
    m = _metrics(tmp_path / "out")
    assert m["termination"] in ("spun_out", "completed", "controller_aborted")
    assert (tmp_path / "out" / "timeseries.csv").is_file()


def test_equilibrium_cache_has_nothing_outside_the_model():
    from controller.equilibrium import EquilibriumSolver

    cache = _EquilibriumCache(EquilibriumSolver())
    assert cache.get(20.0, -1.58) is None
    assert cache.get(20.0, -0.3) is not None  # and it recovers inside the domain


def test_sensor_noise_does_not_make_a_straight_car_spin(tmp_path, capsys):
    # 0.3 rad of sideslip noise on a car driving straight: the measurement crosses the
    # 1 rad spin limit now and then, the car does not
    rc = cli.main(["run", str(DATA / "short-drift.toml"), "--plant", "single-track",
                   "--controller", "driver", "--out", str(tmp_path), "--quiet",
                   "--set", "duration_s=4", "--set", "plant.noise_sideslip_rad=0.3",
                   "--set", "driver.steer_time_s=[0.0]", "--set", "driver.steer_wheel_rad=[0.0]"])
    assert rc == 0, capsys.readouterr().err
    m = _metrics(tmp_path)
    assert m["termination"] == "completed" and not m["spun_out"]
    assert m["max_abs_sideslip_rad"] < 0.05  # the true sideslip of a straight car
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"true_speed_mps", "true_sideslip_rad"} <= set(header)


@pytest.mark.skipif(not LINUX_PROC, reason="needs Linux /proc (a folder nobody can write in)")
@pytest.mark.parametrize("argv", [
    ["run", "no-assist", "--out", "/proc/drift-testbed-x"],
    ["run", "no-assist", "--record", "/proc/drift-testbed-x/a.rrd"],
    ["matrix", "--out", "/proc/drift-testbed-x"],
    ["sweep", "no-assist", "--vary", "mass=1", "--out", "/proc/drift-testbed-x"],
    ["plant-check", "--plant", "single-track", "--out", "/proc/drift-testbed-x"],
])
def test_an_unwritable_output_is_refused_before_the_work(tmp_path, capsys, argv):
    rc = cli.main(argv + ["--quiet"] if argv[0] != "plant-check" else argv)
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write in /proc" in err and err.count("\n") == 1


def test_output_checks_leave_nothing_behind(tmp_path):
    before = set(tmp_path.iterdir())
    output_folder(tmp_path / "new" / "deeper")
    output_file(tmp_path / "x.rrd", (".rrd",))
    assert set(tmp_path.iterdir()) == before
    (tmp_path / "f").write_text("")
    with pytest.raises(ConfigError, match="is not a folder"):
        output_folder(tmp_path / "f" / "sub")


def test_huge_numbers_are_one_line_errors():
    digits = "9" * 400
    with pytest.raises(ConfigError, match=r"duration_s: must be finite, got an integer of 400"):
        scenario_from_dict({**read_scenario_file(DATA / "short-drift.toml"),
                            "duration_s": int(digits)}, "x.toml")
    with pytest.raises(ConfigError, match="x.toml: not valid TOML"):
        parse_toml(f"duration_s = {'9' * 5000}\n", "x.toml")


def test_a_run_shorter_than_one_sample_is_refused():
    data = {**read_scenario_file(DATA / "short-drift.toml"), "duration_s": 0.005}
    with pytest.raises(ConfigError, match="duration_s: 0.005 s is shorter than one controller "
                                          "sample"):
        scenario_from_dict(data, "x.toml")


@pytest.mark.parametrize("text, match", [
    ("0", r"in \[2, 80\] m/s, got 0"), ("-5", "got -5"), ("nan", "got nan"),
    ("1000", "got 1000"), ("", "expected numbers"), ("8,,10", "expected numbers"),
])
def test_plant_check_speeds_are_checked(text, match):
    with pytest.raises(ConfigError, match=match):
        _speeds(text)
    assert _speeds("8,20.5") == (8.0, 20.5)


def test_a_plant_section_that_is_not_a_table_stays_an_error_with_plant():
    with pytest.raises(ConfigError, match="plant: expected a table, got 3"):
        switch_plant({"plant": 3}, "single-track")


def test_two_vary_names_for_one_field_are_refused():
    spec = get_plant_spec("mujoco")
    with pytest.raises(ConfigError, match="plant.friction_scale and friction both set "
                                          "plant.friction_scale"):
        expand_all([Vary("plant.friction_scale", "list", values=[1.0]),
                    Vary("friction", "list", values=[0.8])], spec)


@pytest.mark.parametrize("args, match", [
    (["--scenarios", "no-such-scenario"], "unknown scenario"),
    (["--scenarios", "nominal-convergence"], "the matrix judges drift scenarios"),
    (["--scenarios", "paper-drift,paper-drift"], "paper-drift given more than once"),
    (["--plants", "mujoco,mujoco"], "mujoco given more than once"),
    (["--scenarios", "paper-drift,"], "empty item"),
])
def test_matrix_arguments_are_checked(tmp_path, capsys, args, match):
    rc = cli.main(["matrix", "--out", str(tmp_path), "--quiet", *args])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and err.count("\n") == 1


def test_a_matrix_cell_that_errors_fails_the_command(tmp_path, capsys, monkeypatch):
    import drift_testbed.experiments.matrix as matrix

    def broken(tasks, workers):
        for t in tasks:
            yield {"run_id": t["run_id"], "error": "RuntimeError: boom"}

    monkeypatch.setattr(matrix, "local_results", broken)
    rc = cli.main(["matrix", "--out", str(tmp_path), "--quiet", "--scenarios",
                   "paper-drift", "--plants", "single-track"])
    err = capsys.readouterr().err
    assert rc == 1 and "paper-drift on single-track errored: RuntimeError: boom" in err


def test_replay_refuses_a_malformed_plant_record(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli.main(["run", "no-assist", "--plant", "single-track", "--out", str(run),
                     "--quiet", "--set", "duration_s=0.3"]) == 0
    (run / "plant.json").write_text("{bad")
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and "plant.json: not valid JSON" in err and err.count("\n") == 1


def test_a_viewer_that_fails_leaves_no_empty_recording(tmp_path, capsys):
    rc = cli.main(["run", "no-assist", "--plant", "single-track", "--out", str(tmp_path / "o"),
                   "--quiet", "--set", "duration_s=0.3", "--connect", "notaurl",
                   "--record", str(tmp_path / "b.rrd")])
    assert rc == 0 and "Rerun logging disabled" in capsys.readouterr().err
    assert not (tmp_path / "b.rrd").exists()


def test_a_scheduler_without_workers_is_refused_not_waited_on(tmp_path, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import drift_testbed.sweep.execute as execute

    monkeypatch.setattr(execute, "WORKER_WAIT_S", 2.0)
    with distributed.LocalCluster(host="127.0.0.1", n_workers=0, processes=True,
                                  dashboard_address=None, scheduler_port=0) as cluster:
        rc = cli.main(["sweep", str(DATA / "short-drift.toml"), "--vary", "friction=1.0",
                       "--scheduler", cluster.scheduler_address, "--out", str(tmp_path),
                       "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "no worker joined within 2 s" in err


def test_build_reports_overflowing_floats_by_field():
    from controller.vehicle import VehicleParams

    with pytest.raises(ConfigError, match="vehicle.mass_kg: must be finite"):
        build(VehicleParams, {"mass_kg": 10**400}, "vehicle")
    assert math.isfinite(build(VehicleParams, {"mass_kg": 1500}, "vehicle").mass_kg)


def test_a_folder_is_not_a_scenario_file(tmp_path):
    from drift_testbed.scenario import resolve

    with pytest.raises(ConfigError, match="is a folder, not a scenario file"):
        resolve(str(tmp_path))


def test_a_friction_step_after_the_end_is_refused():
    data = read_scenario_file(DATA / "short-drift.toml")
    data = {**data, "duration_s": 2.0, "plant": {**data["plant"], "friction_step_time_s": 100.0}}
    with pytest.raises(ConfigError, match="friction_step_time_s: 100 s is not before the end"):
        scenario_from_dict(data, "x.toml")


@pytest.mark.parametrize("argv, match", [
    (["plant-check", "--plant", "mujoco:tyre"], "--plant mujoco: 'tyre': expected FIELD=VALUE"),
    (["model-info", "--model", "nosuch"], "--model: unknown MuJoCo model 'nosuch'"),
])
def test_errors_name_the_argument_the_user_gave(capsys, argv, match):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and "--set" not in err


def test_an_empty_vary_value_is_refused_not_dropped():
    from drift_testbed.sweep.plan import parse_vary

    with pytest.raises(ConfigError, match="an empty value between commas"):
        parse_vary("plant.friction_scale=0.5,,0.7")


def test_a_scheduler_that_does_not_answer_is_refused_in_bounded_time(monkeypatch):
    import threading

    import drift_testbed.sweep.execute as execute

    monkeypatch.setattr(execute, "CONNECT_WAIT_S", 0.5)
    never = threading.Event()

    def hanging_client(address, timeout):
        never.wait(30)  # a listener that never finishes the handshake

    try:
        with pytest.raises(ConfigError, match=r"cannot connect \(no answer within 0.5 s\)"):
            execute._connect(hanging_client, "tcp://127.0.0.1:1")
    finally:
        never.set()


def _run_folder(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    assert cli.main(["run", "no-assist", "--plant", "single-track", "--out", str(run),
                     "--quiet", "--set", "duration_s=0.3"]) == 0
    return run


def _rewrite_column(run: Path, column: str, value: str) -> None:
    lines = (run / "timeseries.csv").read_text().splitlines()
    j = lines[0].split(",").index(column)
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[j] = value
        out.append(",".join(cells))
    (run / "timeseries.csv").write_text("\n".join(out) + "\n")


@pytest.mark.parametrize("column, value", [("speed_mps", "nan"), ("x_m", "1e308"),
                                           ("heading_rad", "")])
def test_replay_refuses_a_pose_that_no_run_writes(tmp_path, capsys, column, value):
    run = _run_folder(tmp_path)
    _rewrite_column(run, column, value)
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and f"column {column}:" in err and "not a finite number" in err
    assert not (tmp_path / "r.rrd").exists()


def test_replay_of_a_convergence_folder_says_what_it_is(tmp_path, capsys):
    run = tmp_path / "conv"
    assert cli.main(["run", "nominal-convergence", "--out", str(run), "--quiet",
                     "--set", "duration_s=0.05"]) == 0
    capsys.readouterr()
    rc = cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and "is a convergence run folder" in err


def test_replay_without_states_says_so(tmp_path, capsys):
    run = _run_folder(tmp_path)
    (run / "states.npz").unlink()
    # the run wrote one: a folder without it is damaged, named as such
    assert cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")]) == 2
    err = capsys.readouterr().err
    assert "damaged run folder: missing states.npz" in err and err.count("\n") == 1
    # a folder whose record has none (a layout without the archive): a box car, said
    record_folder(run, "drift")
    assert cli.main(["replay", str(run), "--record", str(tmp_path / "r.rrd")]) == 0
    assert "no states.npz: box car" in capsys.readouterr().out


def test_a_latency_as_long_as_the_run_is_refused():
    data = read_scenario_file(DATA / "short-drift.toml")
    data = {**data, "duration_s": 0.5, "plant": {**data["plant"], "latency_s": 1.0}}
    with pytest.raises(ConfigError, match="plant.latency_s: 1 s is not shorter than the run"):
        scenario_from_dict(data, "x.toml")


@pytest.mark.parametrize("argv", [["run", "paper-drift", "--out", ""],
                                  ["replay", ""], ["matrix", "--out", ""]])
def test_an_empty_path_is_not_the_current_folder(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and "empty path" in capsys.readouterr().err


def test_a_convergence_reference_without_equilibrium_names_the_fields(tmp_path, capsys):
    rc = cli.main(["run", "nominal-convergence", "--out", str(tmp_path), "--quiet",
                   "--set", "convergence.sideslip_ref_rad=1.5"])
    err = capsys.readouterr().err
    assert rc == 2 and "nominal-convergence.toml: convergence.speed_ref_mps / " \
                       "sideslip_ref_rad: no equilibrium at V = 20.0 m/s, beta = 1.5 rad" in err


# --- second pass: sweeps, interruption, drives --------------------------------------------

def test_sweep_run_ids_depend_on_the_plant():
    # resuming a sweep with another --plant once reused the other plant's runs
    from drift_testbed.sweep.plan import plan_runs

    text = (DATA / "short-drift.toml").read_text()
    ids = {name: [p.run_id for p in plan_runs(text, get_plant_spec(name),
                                               [Vary("friction", "grid", values=(0.8, 1.0))],
                                               [], None, None, 0)]
           for name in ("mujoco", "single-track")}
    assert not set(ids["mujoco"]) & set(ids["single-track"])


def _sleep_forever(_):
    import time

    time.sleep(600)


def test_interrupted_pool_stops_workers_that_missed_the_signal(monkeypatch):
    # kill -INT / timeout -s INT reach this process only: waiting for the workers hung
    import concurrent.futures as cf
    import multiprocessing as mp
    import time

    import drift_testbed.sweep.execute as execute

    monkeypatch.setattr(execute, "WORKER_STOP_S", 0.5)
    ex = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
    fut = ex.submit(_sleep_forever, None)
    while not fut.running():
        time.sleep(0.05)
    procs = list(ex._processes.values())
    t0 = time.monotonic()
    execute._stop_workers(ex)
    assert time.monotonic() - t0 < 10 and all(p.exitcode is not None for p in procs)


def test_a_slow_paced_drive_stops_at_ctrl_c_within_a_slice():
    from drift_testbed.drivers.live import SLEEP_SLICE_S, Pacer, PacingSettings
    from drift_testbed.sim.interrupt import SigintFlag

    class Clock:
        now = 0.0

        def __call__(self):
            return self.now

        def sleep(self, dt):
            self.slept.append(dt)
            self.now += dt

    clock = Clock()
    clock.slept = []
    pacer = Pacer(0.01, PacingSettings(realtime_factor=1e-6, priority="normal"),
                  clock=clock, sleep=clock.sleep)
    with SigintFlag() as flag:
        pacer.wait(0)
        clock.sleep(0.0)
        flag.requested = True  # Ctrl-C during the 10 000 s wait for sample 1
        pacer.wait(1)
    assert max(clock.slept) <= SLEEP_SLICE_S and clock.now < 1.0


def test_drive_scripts_take_a_bom_and_refuse_a_header_in_the_middle(tmp_path):
    from drift_testbed.drivers.live import read_script

    bom = tmp_path / "bom.txt"
    bom.write_bytes("\ufeff0 0 20\n1 1 30\n".encode())
    assert read_script(bom).throttle_pct == (20.0, 30.0)
    mid = tmp_path / "mid.txt"
    mid.write_text("0 0 20\ntime_s steer_wheel_rad throttle_pct\n1 1 30\n")
    with pytest.raises(ConfigError, match="mid.txt:2: the header row may only be the first"):
        read_script(mid)


def test_a_driver_model_field_given_twice_is_refused():
    from drift_testbed.commands.population import driver_model

    with pytest.raises(ConfigError, match="lift_probability: given more than once"):
        driver_model(["lift_probability=0.1", "lift_probability=0.3"])


def test_a_population_on_a_scenario_without_a_held_request_is_refused(tmp_path, capsys):
    # it used to run every driver and report "no hold window scored" for each, exit 0
    rc = cli.main(["population", "straight-full-throttle", "--drivers", "2", "--quiet",
                   "--no-plots", "--out", str(tmp_path / "pop")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "never holds a steering request" in err and err.count("\n") == 1
    assert not (tmp_path / "pop" / "summary.json").exists()


@pytest.mark.parametrize("plants", [["single-track", "nosuch"],
                                    ["single-track", "single-track:friction_scale=9"]])
def test_plant_check_checks_every_plant_before_measuring_any(capsys, plants):
    args = ["plant-check"]
    for p in plants:
        args += ["--plant", p]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    # refused before the first plant's measurements began (their progress lines)
    assert "tyre sweep" not in err and len(err.strip().splitlines()) == 1, err
