"""Bad input on the command line: each subcommand's own arguments, --set, paths and
output folders. Each is refused in one line with exit 2 before any work, and leaves
nothing behind (a traceback, a hang or a silent default is a defect)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.commands.args import output_file, output_folder
from drift_testbed.commands.plant_check import _speeds
from drift_testbed.plants import get_plant_spec
from drift_testbed.sweep.plan import Vary, expand_all

DATA = Path(__file__).parent / "data"
LINUX_PROC = sys.platform.startswith("linux") and Path("/proc/self").exists()


@pytest.mark.parametrize("args, message", [
    (["equilibrium", "--speed", "nan", "--sideslip", "0"], "--speed"),
    (["equilibrium", "--speed", "1e300", "--sideslip", "0"], "--speed"),
    (["equilibrium", "--speed", "20", "--sideslip", "inf"], "--sideslip"),
    (["equilibrium", "--speed", "20", "--sideslip", "2"], "--sideslip"),
    (["equilibrium", "--speed", "20", "--sideslip", "0", "--set", "nmpc.x=1"], "vehicle"),
    (["equilibrium", "--speed", "20", "--sideslip", "0", "--set",
      "vehicle.mass_kg=1e300"], "vehicle.mass_kg"),
    (["phase-plane", "--speed", "20", "--steer", "1", "--throttle", "10", "--out", "x.bmpx"],
     "unsupported file type"),
    (["phase-plane", "--speed", "inf", "--steer", "1", "--throttle", "10", "--out", "x.png"],
     "--speed"),
    (["phase-plane", "--speed", "20", "--steer", "100", "--throttle", "10", "--out", "x.png"],
     "--steer"),
    (["phase-plane", "--speed", "20", "--steer", "1", "--throttle", "1e9", "--out", "x.png"],
     "--throttle"),
    (["phase-plane", "--speed", "20", "--steer", "1", "--throttle", "1", "--lambda", "nan",
      "--out", "x.png"], "--lambda"),
    (["phase-plane", "--speed", "20", "--out", "x.png"], "give --speed, --steer and --throttle"),
    (["sweep", "paper-drift", "--vary", "friction=nan"], "finite"),
    (["sweep", "paper-drift", "--vary", "friction=0:1:100000"], "count"),
    (["sweep", "paper-drift", "--vary", "friction=0.5:1:100", "--vary",
      "mass=0.9:1.1:101"], "more than 10000"),
    (["sweep", "paper-drift", "--samples", "1000000", "--vary", "friction"], "--samples"),
    (["sweep", "paper-drift", "--samples", "-3", "--vary", "friction"], "--samples"),
    (["sweep", "paper-drift", "--vary", "friction=1", "--workers", "0"], "--workers"),
    (["sweep", "paper-drift", "--vary", "friction=1", "--seed", "-1"], "--seed"),
    (["sweep", "paper-drift", "--vary", "friction=5"], "friction_scale"),
    (["sweep", "paper-drift", "--vary", "nosuch=1"], "unknown perturbation"),
    (["sweep", "paper-drift"], "at least one --vary"),
    (["bench", "--set", "vehicle.mass_kg=2"], "only nmpc"),
    (["run", "paper-drift", "--set", "plant=5"], "plant: expected a table"),
    (["run", "paper-drift", "--set", "nmpc.horizon_steps.x=1"],
     "nmpc.horizon_steps: expected an integer"),
    (["run", "paper-drift", "--set", "name.x=1"], "'name' is not a section"),
    (["run", "paper-drift", "--set", "=5"], "not a dotted key"),
    (["run", "paper-drift", "--set", "noequals"], "expected section.key=value"),
    (["run", "paper-drift", "--plant", "carla"], "unknown plant"),
    (["run", "paper-drift", "--controller", "pid"], "unknown controller"),
    (["run", "paper-drift", "--record", "x.txt"], "--record"),
    (["replay", "/nonexistent/folder"], "no such folder"),
    (["list", "--plants", "--controllers"], "not allowed"),
])
def test_subcommand_arguments(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert exit_code(args) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written


def exit_code(args) -> int:
    """cli.main's exit code, also for argparse errors (which exit through SystemExit)."""
    try:
        return cli.main(args)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("argv", [["run", "paper-drift"],
                                  ["sweep", "paper-drift", "--vary", "friction=1"]])
def test_out_that_is_a_file_is_refused(tmp_path, capsys, argv):
    f = tmp_path / "file"
    f.write_text("x")
    assert exit_code([*argv, "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and err.count("\n") == 1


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


@pytest.mark.parametrize("argv", [["run", "paper-drift", "--out", ""],
                                  ["replay", ""], ["matrix", "--out", ""]])
def test_an_empty_path_is_not_the_current_folder(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and "empty path" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [
    (["plant-check", "--plant", "mujoco:tyre"], "--plant mujoco: 'tyre': expected FIELD=VALUE"),
    (["model-info", "--model", "nosuch"], "--model: unknown MuJoCo model 'nosuch'"),
])
def test_errors_name_the_argument_the_user_gave(capsys, argv, match):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and "--set" not in err


@pytest.mark.parametrize("text, match", [
    ("0", r"in \[2, 80\] m/s, got 0"), ("-5", "got -5"), ("nan", "got nan"),
    ("1000", "got 1000"), ("", "expected numbers"), ("8,,10", "expected numbers"),
])
def test_plant_check_speeds_are_checked(text, match):
    with pytest.raises(ConfigError, match=match):
        _speeds(text)
    assert _speeds("8,20.5") == (8.0, 20.5)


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


def test_two_vary_names_for_one_field_are_refused():
    spec = get_plant_spec("mujoco")
    with pytest.raises(ConfigError, match="plant.friction_scale and friction both set "
                                          "plant.friction_scale"):
        expand_all([Vary("plant.friction_scale", "list", values=[1.0]),
                    Vary("friction", "list", values=[0.8])], spec)


def test_an_empty_vary_value_is_refused_not_dropped():
    from drift_testbed.sweep.plan import parse_vary

    with pytest.raises(ConfigError, match="an empty value between commas"):
        parse_vary("plant.friction_scale=0.5,,0.7")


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


@pytest.mark.parametrize("argv", [["--help"], ["-h", "run"]])
def test_help_lists_every_command(capsys, argv):
    with pytest.raises(SystemExit) as done:
        cli.main(argv)
    assert done.value.code == 0
    listing = capsys.readouterr().out
    for name in cli.COMMAND_MODULES:
        assert name.replace("_", "-") in listing, name


def test_a_misspelt_command_is_one_line_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["rnu", "paper-drift"])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'rnu'" in err and "'run'" in err


def test_a_command_imports_only_its_own_module():
    # in a fresh interpreter: this one has imported every command by now
    import subprocess

    code = ("import sys\nfrom drift_testbed import cli\ncli.main(['list'])\n"
            "print(sorted(m for m in sys.modules if m.startswith('drift_testbed.commands.')"
            " and m != 'drift_testbed.commands.args'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "['drift_testbed.commands.list']"


def test_mujoco_is_imported_only_by_a_run_that_builds_a_mujoco_plant(tmp_path):
    # a fresh interpreter: a run on the single-track plant lists every plant (the registry
    # loads the MuJoCo plant's module) but never loads mujoco itself
    import subprocess

    code = ("import sys\nfrom drift_testbed import cli\n"
            f"rc = cli.main(['run', 'straight-full-throttle', '--plant', 'single-track', "
            f"'--set', 'duration_s=0.1', '--no-plots', '--quiet', '--out', {str(tmp_path)!r}])\n"
            "import drift_testbed.plants.mujoco.plant as plant\n"
            "print(rc, 'mujoco' in sys.modules)\n"
            "print(plant.mujoco.mjtWarning.mjWARN_INERTIA == 0, 'mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    # then the first use loads it, and the plant's modules see the real package
    assert out.stdout.splitlines()[-2:] == ["0 False", "True True"]
