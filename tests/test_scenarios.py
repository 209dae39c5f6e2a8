"""Scenario files: loading, overrides and one-line errors for bad input."""

import pytest
from in_process import run_cli

from controller.errors import ConfigError
from drift_testbed import scenario as sc

GOOD = """
name = "t"
kind = "drift"
duration_s = 2.0
[plant]
type = "single-track"
[driver]
steer_time_s = [0.0, 1.0]
steer_wheel_rad = [0.0, 1.0]
"""


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_builtin_scenarios_all_load():
    names = sc.builtin_scenarios()
    for required in ("nominal-convergence", "paper-drift", "paper-drift-right", "no-assist",
                     "straight-full-throttle", "normal-cornering"):
        assert required in names
    for name in names:
        s = sc.load(name)
        assert s.name == name


def test_overrides_apply(tmp_path):
    s = sc.load(str(write(tmp_path, GOOD)), ["nmpc.horizon_steps=30", "duration_s=3",
                                              "supervisor.activation_lambda=0.8"])
    assert s.nmpc.horizon_steps == 30
    assert s.duration_s == 3.0
    assert s.supervisor.activation_lambda == 0.8


def test_paper_drift_right_mirrors_left():
    left, right = sc.load("paper-drift"), sc.load("paper-drift-right")
    assert right.driver.steer_wheel_rad == tuple(-v for v in left.driver.steer_wheel_rad)
    assert right.driver.throttle_pct == left.driver.throttle_pct


@pytest.mark.parametrize("edit,field", [
    (GOOD + "bogus = 1\n", "bogus"),
    (GOOD.replace("duration_s = 2.0", "duration_s = -2.0"), "duration_s"),
    (GOOD.replace("duration_s = 2.0", 'duration_s = "long"'), "duration_s"),
    (GOOD.replace("[0.0, 1.0]\nsteer_wheel", "[1.0, 0.0]\nsteer_wheel"), "steer_time_s"),
    (GOOD + "[nmpc]\nhorizon_steps = 2.5\n", "horizon_steps"),
    (GOOD + "[nmpc]\nhorizon_step = 20\n", "horizon_step"),
    (GOOD.replace('type = "single-track"', 'type = "carla"'), "plant.type"),
    (GOOD + "[vehicle]\nmass_kg = -3\n", "mass_kg"),
])
def test_invalid_files_name_the_field(tmp_path, edit, field):
    p = write(tmp_path, edit)
    with pytest.raises(ConfigError, match=field) as err:
        sc.load(str(p))
    assert str(p) in str(err.value)


@pytest.mark.parametrize("args", [
    ["run", "no-such-scenario"],
    ["run", "nominal-convergence", "--set", "nmpc.horizon_steps=abc"],
    ["run", "nominal-convergence", "--set", "nmpc.nonsense=1"],
])
def test_cli_errors_are_one_line_exit_2(args, tmp_path):
    p = run_cli(*args, "--out", str(tmp_path / "o"))
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_cli_bad_file_names_file_and_field(tmp_path):
    p = write(tmp_path, GOOD + "wat = 3\n")
    r = run_cli("run", str(p), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert str(p) in r.stderr and "wat" in r.stderr


def test_list_shows_builtins():
    r = run_cli("list")
    assert r.returncode == 0
    assert "paper-drift" in r.stdout and "nominal-convergence" in r.stdout


def test_no_assist_uses_the_paper_drift_inputs():
    drift, bare = sc.load("paper-drift"), sc.load("no-assist")
    assert bare.controller == "driver" and drift.controller == "assisted"
    assert bare.initial_speed_mps == drift.initial_speed_mps
    for t in (0.0, 2.5, 4.9, 5.0, 10.0, 14.9):
        assert bare.driver.steer(t) == drift.driver.steer(t)
        assert bare.driver.throttle(t) == drift.driver.throttle(t)


def test_model_info_set_uses_the_typed_parser():
    import json

    r = run_cli("model-info", "--json", "--set", "mass_scale=1.1")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["mass_kg"] == pytest.approx(1.1 * 1937.0, rel=1e-6)
    for bad in ("bogus=1", "mass_scale=abc", "plant.mass_scale=1.1"):
        r = run_cli("model-info", "--set", bad)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, bad
