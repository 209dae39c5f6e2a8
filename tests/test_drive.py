"""drift-testbed drive: live driver, pacing, inputs, recording, exact replay, viewer."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.drivers import ScriptedDriver, recording
from drift_testbed.drivers.gamepad import (
    GamepadSettings,
    load_pygame,
    stick_to_wheel,
    trigger_to_pedal,
)
from drift_testbed.drivers.live import (
    KEY_END,
    KEY_HOME,
    KEY_LEFT,
    KEY_RIGHT,
    KEY_SPACE,
    KEY_UP,
    KeyboardInput,
    Pacer,
    PacingSettings,
    quantise,
    read_script,
)
from drift_testbed.drivers.recording import InputRecorder, dump_toml
from drift_testbed.runs.drive import drive, parse_input
from drift_testbed.scenario import DriverTable, load, scenario_from_dict
from drift_testbed.tasks.metrics import request_spans, steady_steering_spans

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"
# short-drift's timeline as a person would key it: approach, floor it at 3 s, hold,
# centre and lift at 6.5 s; 8 s so the test stays short (the controller is active 3-8 s)
SCRIPT = """# time_s, steer_wheel_rad, throttle_pct
time_s steer_wheel_rad throttle_pct
0.0  0.0  30
3.0  2.0  30
3.05 2.0  100
6.5  2.0  100
7.5  0.0  0
"""
TIMING_COLUMNS = {"solve_time_ms", "preparation_ms", "feedback_ms"}


def _script(tmp_path: Path, text: str = SCRIPT) -> Path:
    p = tmp_path / "inputs.txt"
    p.write_text(text)
    return p


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --- the reproduction ----------------------------------------------------------------------

def test_a_scripted_drive_replays_sample_for_sample(tmp_path, capsys):
    out, replay = tmp_path / "drive", tmp_path / "replay"
    code = cli.main(["drive", str(SHORT), "--input", f"script:{_script(tmp_path)}",
                     "--headless", "--realtime-factor", "5", "--priority", "normal",
                     "--duration", "8", "--out", str(out), "--no-plots", "--quiet"])
    assert code == 0
    report = capsys.readouterr().out
    assert "% on time" in report and "drive.toml" in report
    m = json.loads((out / "metrics.json").read_text())
    rt = m["drive"]["realtime"]
    assert rt["samples"] == 800 and rt["paced"] and 0.0 <= rt["on_time_share"] <= 1.0
    assert {"late_samples", "overruns", "lateness_ms", "work_ms"} <= set(rt)
    assert m["activated_at_s"] is not None  # the recorded drive exercises the NMPC

    assert cli.main(["run", str(out / "drive.toml"), "--out", str(replay), "--quiet"]) == 0
    a, b = _rows(out / "timeseries.csv"), _rows(replay / "timeseries.csv")
    assert len(a) == len(b) == 800
    assert list(a[0]) == list(b[0])
    for column in a[0]:
        if column in TIMING_COLUMNS:
            continue
        assert [r[column] for r in a] == [r[column] for r in b], column
    r = json.loads((replay / "metrics.json").read_text())
    for key in ("activated_at_s", "hold_windows_s", "hold_sideslip_rms_error_rad",
                "max_abs_sideslip_rad", "termination"):
        assert m[key] == r[key], key


def test_the_recorded_scenario_is_the_base_with_hold_tables(tmp_path):
    out = tmp_path / "d"
    code = cli.main(["drive", str(SHORT), "--input", f"script:{_script(tmp_path)}",
                     "--headless", "--realtime-factor", "0", "--duration", "0.5",
                     "--out", str(out), "--no-plots", "--quiet"])
    assert code == 0
    data = tomllib.loads((out / "drive.toml").read_text())
    base = tomllib.loads(SHORT.read_text())
    assert data["name"] == "short-drift-drive" and data["duration_s"] == 0.5
    assert data["driver"]["interpolation"] == "hold"
    assert data["plant"] == base["plant"] and data["seed"] == base["seed"]
    # run-length: the ramp changes every sample, the pedal never (30 % throughout)
    assert len(data["driver"]["steer_time_s"]) == 50
    assert data["driver"]["throttle_time_s"] == [0.0]
    assert data["driver"]["throttle_pct"] == [30.0]
    sc = load(str(out / "drive.toml"))
    assert sc.driver.steer(0.49) == data["driver"]["steer_wheel_rad"][-1]


def test_a_full_recording_ends_the_drive_and_still_replays(tmp_path, monkeypatch):
    monkeypatch.setattr(recording, "MAX_TABLE_POINTS", 40)
    spec = parse_input(f"script:{_script(tmp_path)}")
    data = tomllib.loads(SHORT.read_text())
    res = drive(data, str(SHORT), spec, tmp_path / "d", headless=True, duration_s=2.0,
                pacing=PacingSettings(realtime_factor=0.0), plots=False)
    assert res.ended_by.startswith("recording full")
    # not Ctrl-C: metrics.json alone tells the two apart
    assert res.metrics["termination"] == "ended_by_driver"
    assert any(e["kind"] == "ended_by_driver" for e in res.metrics["events"])
    # the drive is judged like any run; the driver ending it is not a cut-short run
    criteria = {c["name"]: c for c in res.metrics["verdict"]["criteria"]}
    assert res.metrics["verdict"]["task"] == "drift-v1" and criteria["ran_to_end"]["passed"]
    assert res.metrics["drive"]["realtime"]["samples"] == 40
    sc = load(str(tmp_path / "d" / "drive.toml"))
    assert sc.duration_s == pytest.approx(0.4) and len(sc.driver.steer_time_s) == 40


# --- the "hold" driver table ----------------------------------------------------------------

def test_hold_tables_give_each_sample_its_own_value():
    tb = DriverTable(steer_time_s=(0.0, 0.01, 0.02), steer_wheel_rad=(0.1, 0.2, 0.3),
                     throttle_time_s=(0.0, 0.015), throttle_pct=(10.0, 20.0),
                     interpolation="hold")
    d = ScriptedDriver(tb, 0.01)
    # times k * 0.01 computed as the loop does, including ones that are not exact
    assert [d.sample(k * 0.01).steer_wheel_rad for k in range(4)] == [0.1, 0.2, 0.3, 0.3]
    assert [d.sample(k * 0.01).throttle_pct for k in range(3)] == [10.0, 10.0, 20.0]
    s = d.sample(0.01)
    assert s.held_steer_wheel_rad == s.steer_wheel_rad == 0.2
    assert d.sample(0.3 * 0.1 * 0.1 * 10 * 10).steer_wheel_rad == 0.3  # 0.30000000000000004


def test_linear_tables_are_unchanged():
    tb = DriverTable(steer_time_s=(0.0, 1.0), steer_wheel_rad=(0.0, 1.0))
    s = ScriptedDriver(tb, 0.01).sample(0.5)
    assert s.steer_wheel_rad == 0.5 and s.held_steer_wheel_rad == pytest.approx(0.505)


@pytest.mark.parametrize("field, value, message", [
    ("interpolation", "cubic", "must be one of"),
    ("hold_windows_s", [[5.0, 3.0]], "start < end"),
    ("hold_windows_s", [[1.0]], "[start, end]"),
    ("hold_windows_s", [[1.0, 2.0]] * 1001, "more than 1000"),
])
def test_bad_driver_fields_name_the_field(field, value, message):
    data = tomllib.loads(SHORT.read_text())
    data["driver"][field] = value
    with pytest.raises(ConfigError, match=f"driver.{field}.*{message[:10]}".replace("[", r"\[")):
        scenario_from_dict(data, "x.toml")


def test_steady_steering_spans_of_hold_tables_and_explicit_windows():
    hold = DriverTable(steer_time_s=(0.0, 1.0, 4.0, 5.0, 9.0),
                       steer_wheel_rad=(0.0, 1.5, 1.5, 1.2, 0.0), interpolation="hold")
    assert steady_steering_spans(hold, 0.05, 12.0) == [(1.0, 5.0), (5.0, 9.0)]
    tail = DriverTable(steer_time_s=(0.0, 2.0), steer_wheel_rad=(0.0, 1.5),
                       interpolation="hold")
    assert steady_steering_spans(tail, 0.05, 12.0) == [(2.0, 12.0)]
    # the drift task scores explicit windows as they are given
    given_ = DriverTable(steer_time_s=(0.0, 2.0), steer_wheel_rad=(0.0, 1.5),
                         hold_windows_s=((3.0, 8.0),))
    assert request_spans(given_, 0.05, 100.0, 12.0) == [(3.0, 8.0)]


# --- TOML writer --------------------------------------------------------------------------

_keys = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1,
                max_size=8)
_scalars = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1),
                     st.floats(allow_nan=False), st.text(max_size=20))
_arrays = st.lists(st.floats(allow_nan=False), max_size=40) | st.lists(
    st.text(max_size=5), max_size=5) | st.lists(st.lists(st.integers(), max_size=3),
                                                max_size=3)
_tables = st.recursive(st.dictionaries(_keys, _scalars | _arrays, max_size=5),
                       lambda inner: st.dictionaries(_keys, _scalars | _arrays | inner,
                                                     max_size=4), max_leaves=20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=_tables)
def test_dump_toml_reads_back_as_the_same_data(data):
    assert tomllib.loads(dump_toml(data, "a header\nof two lines")) == data


def test_dump_toml_writes_builtin_scenarios_that_load_the_same():
    for name in ("paper-drift", "no-assist", "nominal-convergence"):
        path = Path(__file__).parent.parent / "scenarios" / f"{name}.toml"
        data = tomllib.loads(path.read_text())
        text = dump_toml(data)
        assert tomllib.loads(text) == data
        a, b = scenario_from_dict(data, "a"), scenario_from_dict(tomllib.loads(text), "a")
        assert a.driver == b.driver and a.nmpc == b.nmpc and a.plant == b.plant


def test_recorder_keeps_changes_only_and_knows_when_it_is_full(monkeypatch):
    rec = InputRecorder(0.01)
    for k, (s, p) in enumerate([(0.0, 20.0), (0.0, 20.0), (0.1, 20.0), (0.1, 100.0)]):
        rec.on_step({"driver_steer_rad": s, "driver_throttle_pct": p, "time_s": k / 100},
                    None, None)
    sec = rec.driver_section()
    assert sec["steer_time_s"] == [0.0, 0.02] and sec["steer_wheel_rad"] == [0.0, 0.1]
    assert sec["throttle_time_s"] == [0.0, 0.03] and rec.duration_s() == 0.04
    monkeypatch.setattr(recording, "MAX_TEXT_FILE_BYTES", rec.bytes + 200)
    for k in range(10):
        rec.on_step({"driver_steer_rad": 0.2 + k / 100, "driver_throttle_pct": 50.0 + k},
                    None, None)
        if rec.full:
            break
    assert rec.full and rec.bytes <= recording.MAX_TEXT_FILE_BYTES


# --- pacing -------------------------------------------------------------------------------

class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.now += dt


def test_pacer_counts_late_samples_overruns_and_resyncs():
    clock = FakeClock()
    p = Pacer(0.01, PacingSettings(priority="normal"), clock=clock, sleep=clock.sleep)
    p.wait(0)
    clock.now += 0.003      # sample 0 works 3 ms
    p.wait(1)               # waits to 100.01: on time
    clock.now += 0.012      # sample 1 overruns (12 ms)
    p.wait(2)               # starts at 100.022: 2 ms late
    clock.now += 0.001
    p.wait(3)               # waits to 100.03
    clock.now += 0.5        # a stall
    p.wait(4)               # 490 ms late: late, and the schedule restarts
    clock.now += 0.002
    p.wait(5)               # on time again on the new schedule
    p.finish()
    r = p.report()
    assert (r["samples"], r["late_samples"], r["overruns"], r["resyncs"]) == (6, 2, 2, 1)
    assert r["on_time_share"] == pytest.approx(4 / 6)
    assert r["lateness_ms"]["max"] == pytest.approx(490.0)


def test_unpaced_pacer_never_waits():
    clock = FakeClock()
    p = Pacer(0.01, PacingSettings(realtime_factor=0.0), clock=clock,
              sleep=lambda dt: pytest.fail("slept"))
    for k in range(3):
        p.wait(k)
    r = p.report()
    assert not r["paced"] and r["late_samples"] is None and r["samples"] == 3


@pytest.mark.parametrize("field, value", [("realtime_factor", -1.0),
                                          ("realtime_factor", 1000.0),
                                          ("late_threshold_ms", 0.0), ("priority", "high")])
def test_bad_pacing_settings(field, value):
    with pytest.raises(ConfigError, match=f"PacingSettings.{field}"):
        PacingSettings(**{field: value})


# --- inputs -------------------------------------------------------------------------------

def test_keyboard_presses_move_a_rate_limited_wheel_and_pedal():
    kb = KeyboardInput()
    kb.set_initial(0.0, 20.0)
    for _ in range(2):
        kb.press(KEY_LEFT)
    kb.press(KEY_SPACE)
    kb.read(0.0)
    s1, p1 = kb.read(0.1)
    assert s1 == pytest.approx(0.15) and p1 == pytest.approx(40.0)  # 1.5 rad/s, 200 %/s
    for t in (0.2, 0.3, 0.4, 0.5):
        s, p = kb.read(t)
    assert s == pytest.approx(0.5) and p == pytest.approx(100.0)
    kb.press(KEY_HOME)
    kb.press(KEY_END)
    for t in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1):
        s, p = kb.read(t)
    assert s == pytest.approx(0.0) and p == pytest.approx(0.0)


def test_a_held_key_cannot_run_the_target_away():
    kb = KeyboardInput()
    for _ in range(30):  # a second of auto-repeat at once
        kb.press(KEY_RIGHT)
    kb.read(0.0)
    assert kb.target_steer == pytest.approx(-kb.settings.steer_max_lead_rad)
    kb.press(KEY_UP)
    kb.read(0.01)
    assert kb.target_pedal == 25.0


def test_quantise_bounds_and_rounds():
    assert quantise(1.234567, 55.556) == (1.2346, 55.56)
    assert quantise(-20.0, 150.0) == (round(-3 * math.pi, 4), 100.0)
    assert quantise(-0.00001, -1.0) == (0.0, 0.0)
    assert math.copysign(1.0, quantise(-0.00001, 0.0)[0]) == 1.0


def test_script_rows_are_read_and_interpolated(tmp_path):
    sc = read_script(_script(tmp_path))
    assert sc.time_s == (0.0, 3.0, 3.05, 6.5, 7.5) and sc.end_s == 7.5


@pytest.mark.parametrize("text, message", [
    ("", "no input rows"),
    ("0 0\n", "expected 3 columns"),
    ("0 a 1\n", "expected numbers"),
    ("0 0 0\n0 0 0\n", "times must increase"),
    ("0 0 101\n", "throttle_pct 101 outside"),
    ("0 10 1\n", "steer_wheel_rad 10 outside"),
    ("-1 0 0\n", "time_s -1 outside"),
    ("0 nan 0\n", "finite"),
])
def test_bad_scripts_are_one_line_naming_the_row(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message) as err:
        read_script(_script(tmp_path, text))
    assert "\n" not in str(err.value) and "inputs.txt" in str(err.value)


def test_gamepad_mapping():
    s = GamepadSettings()
    assert stick_to_wheel(0.05, s) == 0.0  # dead zone
    assert stick_to_wheel(-1.0, s) == pytest.approx(3.0)  # stick left = wheel left (+)
    assert stick_to_wheel(1.0, s) == pytest.approx(-3.0)
    assert trigger_to_pedal(-1.0) == 0.0 and trigger_to_pedal(0.99) == 100.0
    assert trigger_to_pedal(0.0) == pytest.approx(50.0)
    with pytest.raises(ConfigError, match="must differ"):
        GamepadSettings(steer_axis=2, throttle_axis=2)


def test_a_missing_pygame_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(ConfigError, match=r"pip install 'drift-testbed\[drive\]'"):
        load_pygame()


# --- the command line ---------------------------------------------------------------------

def _run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "drift_testbed.cli", *args],
                          capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize("args, message", [
    (["--input", "mouse"], "use keyboard, gamepad or script:FILE"),
    (["--input", "keyboard", "--headless"], "reads keys through the viewer window"),
    (["--input", "script:/nonexistent/x.txt", "--headless"], "not found"),
    (["--realtime-factor", "-1"], "--realtime-factor"),
    (["--duration", "0"], "--duration"),
    (["--priority", "max"], "--priority"),
])
def test_bad_drive_arguments_exit_2_in_one_line(args, message, capsys):
    try:
        code = cli.main(["drive", *args])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_without_a_display_the_viewer_fails_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = _run("drive", str(SHORT), "--input", f"script:{_script(tmp_path)}", "--out",
               str(tmp_path / "d"), env=env)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().count("\n") == 0 and "viewer cannot open" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "d").exists()


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
@pytest.mark.parametrize("plant", ["mujoco", "single-track"])  # its own MJCF / the proxy car
def test_the_viewer_path_under_xvfb(tmp_path, plant):
    out = tmp_path / "d"
    res = subprocess.run(
        ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", sys.executable, "-m",
         "drift_testbed.cli", "drive", str(SHORT), "--input", f"script:{_script(tmp_path)}",
         "--plant", plant, "--duration", "1.5", "--realtime-factor", "1", "--priority",
         "normal", "--out", str(out), "--no-plots"], capture_output=True, text=True,
        timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["drive"]["viewer"] and m["drive"]["viewer_frames"] > 0
    assert load(str(out / "drive.toml")).duration_s == 1.5


def test_ctrl_c_keeps_a_drive_that_replays(tmp_path):
    out, replay = tmp_path / "d", tmp_path / "r"
    proc = subprocess.Popen(
        [sys.executable, "-m", "drift_testbed.cli", "drive", str(SHORT), "--input",
         f"script:{_script(tmp_path)}", "--headless", "--realtime-factor", "1", "--priority",
         "normal", "--duration", "60", "--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # as in a terminal: a CI shell may start us with SIGINT ignored, which the child
        # would inherit (and rightly keep ignoring)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # the first progress line comes from inside the loop (its Ctrl-C flag is set by then)
    first = proc.stderr.readline()
    assert "drive short-drift:" in first, first
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    sc = load(str(out / "drive.toml"))
    assert 0 < sc.duration_s < 60
    assert cli.main(["run", str(out / "drive.toml"), "--out", str(replay), "--quiet"]) == 0
    a, b = _rows(out / "timeseries.csv"), _rows(replay / "timeseries.csv")
    assert len(a) == len(b) == round(sc.duration_s / 0.01)
    keep = [c for c in a[0] if c not in TIMING_COLUMNS]
    assert [[r[c] for c in keep] for r in a] == [[r[c] for c in keep] for r in b]


def test_no_gamepad_is_one_line():
    from drift_testbed.drivers.gamepad import GamepadInput

    try:
        load_pygame()
    except ConfigError:
        pytest.skip("pygame is not installed (extra [drive])")
    source = GamepadInput()
    try:
        source.start()
    except ConfigError as exc:
        assert "no gamepad found" in str(exc)
    else:  # a machine with a gamepad plugged in
        source.close()
        pytest.skip("a gamepad is connected")
    finally:
        source.close()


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
