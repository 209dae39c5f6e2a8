"""Packages from outside drift-testbed, installed as a user installs them, used with no
change to drift_testbed:

- the example plant (tests/plugins/toy_plant): listed, checked with the contract in one
  call, run on a scenario, swept on local workers and on a Dask cluster, refusing a
  field it does not model;
- the example controller (tests/plugins/toy_controller): listed and run through
  paper-drift to its end;
- a deliberately broken plug-in (its import fails): listed as broken, every other plant
  and controller works, selecting it is one line and exit 2;
- the project's own tests collect the same cases with and without an outside plant
  installed, and DRIFT_TESTBED_TEST_PLUGINS=1 adds it.

Each is installed with pip into a temporary folder put on PYTHONPATH of the commands and
workers this test starts, so the developer's environment is left as it was.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# one xdist worker for the module: its module-scoped fixtures (the plug-ins' pip installs) are
# built once, not once per worker
pytestmark = pytest.mark.xdist_group("plugins")

ROOT = Path(__file__).parent.parent
PLUGINS = Path(__file__).parent / "plugins"
# paper-drift up to the end of its first hold: activation at 5 s, scored hold 7-12 s
SHORT = ["--set", "duration_s=12.0"]
BROKEN_PYPROJECT = """
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "broken-plugin"
version = "0.1.0"
requires-python = ">=3.11"

[project.entry-points."drift_testbed.plants"]
broken-car = "broken_plugin:SPEC"

[project.entry-points."drift_testbed.controllers"]
broken-ctl = "broken_plugin:CONTROLLER"

[tool.setuptools]
packages = ["broken_plugin"]
"""
# what a plug-in with a missing optional dependency does on import
BROKEN_MODULE = "import a_dependency_that_is_not_installed  # noqa: F401\n"
BROKEN_ERROR = "ModuleNotFoundError: No module named 'a_dependency_that_is_not_installed'"


def _install(root: Path, *packages: Path) -> dict:
    """pip-install the packages into root/site; the environment that sees them."""
    site = root / "site"
    for package in packages:
        src = root / "src" / package.name
        shutil.copytree(package, src)  # pip writes build files next to the sources
        subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--no-build-isolation", "--target", str(site), str(src)],
                       check=True, capture_output=True, text=True)
    env = dict(os.environ)
    env.pop("DRIFT_TESTBED_TEST_PLUGINS", None)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    return env


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory) -> dict:
    return _install(tmp_path_factory.mktemp("plugin"), PLUGINS / "toy_plant",
                    PLUGINS / "toy_controller")


@pytest.fixture(scope="module")
def broken_env(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("broken")
    broken = root / "broken_plugin"
    (broken / "broken_plugin").mkdir(parents=True)
    (broken / "pyproject.toml").write_text(BROKEN_PYPROJECT)
    (broken / "broken_plugin" / "__init__.py").write_text(BROKEN_MODULE)
    return _install(root, broken, PLUGINS / "toy_plant")


def cli(env, *args, timeout=600, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drift_testbed.cli", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


# --- the example plant ---------------------------------------------------------------------

def test_outside_plant_is_registered_and_listed(plugin_env):
    out = cli(plugin_env, "list", "--plants")
    assert out.returncode == 0, out.stderr
    assert "toy-bicycle" in out.stdout and "example plug-in" in out.stdout
    assert "[plug-in: toy-plant]" in out.stdout
    assert "does not model (refused): cog_shift_m" in out.stdout


def test_outside_plant_keeps_the_plant_contract(plugin_env, tmp_path):
    """The contract, run the two ways a plug-in author runs it on their plant."""
    code = ("from drift_testbed.plants.contract import check_plant\n"
            "print('contract kept:', ', '.join(check_plant('toy-bicycle')))\n")
    out = subprocess.run([sys.executable, "-c", code], env=plugin_env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "contract kept: reset_sets_the_planar_state" in out.stdout
    assert "friction_step_changes_the_road_at_its_time" in out.stdout
    out = subprocess.run([sys.executable, "-m", "drift_testbed.plants.contract",
                          "toy-bicycle"], env=plugin_env, cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "toy-bicycle: latency_delays_the_measurement: ok" in out.stdout
    assert ("toy-bicycle: wheel_data_follow_the_conventions: skipped (does not declare the "
            "capability wheel_data)") in out.stdout


def test_paper_drift_runs_on_the_outside_plant(plugin_env, tmp_path):
    out = cli(plugin_env, "run", "paper-drift", "--plant", "toy-bicycle", *SHORT,
              "--out", str(tmp_path), "--quiet")
    assert out.returncode == 0, out.stderr
    # the MuJoCo-only field of paper-drift's [plant] is dropped, and the user is told
    assert "dropped [plant] fields it does not model: model" in out.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["plant"] == "toy-bicycle"  # labelled by the plant that ran
    assert m["termination"] == "completed" and m["activated_at_s"] == pytest.approx(5.0)
    assert not m["spun_out"]
    for name in ("timeseries.csv", "states.npz", "time_history.png"):
        assert (tmp_path / name).is_file()


def test_a_field_the_outside_plant_does_not_model_is_refused(plugin_env, tmp_path):
    out = cli(plugin_env, "run", "paper-drift", "--plant", "toy-bicycle", "--set",
              "plant.cog_shift_m=0.05", "--out", str(tmp_path / "run"), "--quiet")
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1, out.stderr
    assert "plant.cog_shift_m: plant 'toy-bicycle' does not model cog_shift_m" in out.stderr
    assert not (tmp_path / "run").exists()


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_two_run_sweep_on_two_local_workers(plugin_env, tmp_path):
    out = cli(plugin_env, "sweep", "paper-drift", "--plant", "toy-bicycle", *SHORT,
              "--vary", "friction=0.95,1.0", "--workers", "2", "--no-plots", "--quiet",
              "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    rows = _rows(tmp_path / "results.csv")
    assert [r["friction"] for r in rows] == ["0.95", "1.0"]
    assert all(r["error"] == "" for r in rows)  # both ran on the plug-in, in fresh workers
    for r in rows:
        m = json.loads((tmp_path / "runs" / r["run_id"] / "metrics.json").read_text())
        assert m["plant"] == "toy-bicycle"


def test_two_run_sweep_on_a_dask_cluster(plugin_env, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed", reason="needs the [cluster] extra")
    # the workers get the plug-in the way remote workers would: installed in their own
    # environment (they are spawned with this process's sys.path)
    for folder in reversed(plugin_env["PYTHONPATH"].split(os.pathsep)):
        monkeypatch.syspath_prepend(folder)
    with distributed.LocalCluster(host="127.0.0.1", processes=True, n_workers=2,
                                  threads_per_worker=1, dashboard_address=":0",
                                  scheduler_port=0) as lc:
        out = cli(plugin_env, "sweep", "paper-drift", "--plant", "toy-bicycle", *SHORT,
                  "--vary", "friction=0.95,1.0", "--scheduler", lc.scheduler_address,
                  "--no-plots", "--quiet", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    rows = _rows(tmp_path / "results.csv")
    assert len(rows) == 2 and all(r["error"] == "" for r in rows)


# --- the example controller ----------------------------------------------------------------

def test_outside_controller_is_listed(plugin_env):
    out = cli(plugin_env, "list", "--controllers")
    assert out.returncode == 0, out.stderr
    assert "toy-lqr" in out.stdout and "[plug-in: toy-controller]" in out.stdout


@pytest.mark.slow
def test_a_drift_runs_to_its_end_with_the_outside_controller(plugin_env, tmp_path):
    # the 14 s cut of paper-drift (full throttle at 3 s, released at 9-10 s): the whole
    # activation-hold-handover cycle in a third of paper-drift's 40 s
    out = cli(plugin_env, "run", str(ROOT / "tests" / "data" / "short-drift.toml"),
              "--controller", "toy-lqr", "--no-plots", "--out", str(tmp_path), "--quiet")
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1].endswith("states.npz, plant.json")  # no plots
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == "toy-lqr" and m["termination"] == "completed"
    # the supervisor gave it authority at full throttle and took it back after the release
    assert m["activated_at_s"] == pytest.approx(3.0)
    assert 10.0 < m["deactivated_at_s"] < 14.0
    assert m["nmpc"] is None  # no NMPC, no solver statistics
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.slow
def test_the_outside_controller_is_scored_like_any_other(plugin_env, tmp_path):
    """`score --quick` on the outside controller and the outside plant: every study runs
    and is counted by the one verdict (the toy-lqr's numbers are its own). What is tested
    is the counting, so the runs are cut to 7 s (past the activation at 5 s) with the
    friction drop moved to 6.5 s, inside the run (a step after the end is refused)."""
    out = cli(plugin_env, "score", "--controller", "toy-lqr", "--quick", "--plants",
              "toy-bicycle", "--samples", "1", "--drivers", "1", "--workers", "1",
              "--set", "duration_s=7", "--set", "plant.friction_step_time_s=6.5",
              "--out", str(tmp_path), "--quiet", timeout=1800)
    assert out.returncode == 0, out.stderr
    card = json.loads((tmp_path / "scorecard.json").read_text())
    assert card["controller"] == "toy-lqr" and card["plants"] == ["toy-bicycle"]
    assert set(card["studies"]) == {"matrix", "low_friction", "envelope", "monte_carlo",
                                    "population"}
    counts = card["verdict_counts"]["toy-bicycle"]
    assert counts["runs"] == 4 + 1 + 2 + 1 + 1  # matrix, mu 0.5, envelope, draw, driver
    assert 0 <= counts["passed"] <= counts["runs"]
    assert "drift-v1" in card["tasks"] and "quiet-v1" in card["tasks"]
    assert "| matrix" in (tmp_path / "scorecard.md").read_text()
    assert (tmp_path / "scorecard.png").stat().st_size > 0


# --- a broken plug-in breaks nothing else --------------------------------------------------

def test_a_broken_plug_in_is_listed_as_broken(broken_env):
    out = cli(broken_env, "list", "--plants")
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if x.startswith("broken-car"))
    assert line == ("broken-car     BROKEN: plant plug-in 'broken-car' (broken_plugin:SPEC, "
                    f"from broken-plugin) failed to load: {BROKEN_ERROR}")
    for name in ("mujoco", "single-track", "toy-bicycle"):
        assert f"\n{name} " in f"\n{out.stdout}"
    out = cli(broken_env, "list", "--controllers")
    assert out.returncode == 0 and "broken-ctl     BROKEN: controller plug-in" in out.stdout


def test_a_broken_plug_in_leaves_the_other_plants_working(broken_env, tmp_path):
    out = cli(broken_env, "run", "straight-full-throttle", "--set", "duration_s=1.0",
              "--no-plots", "--out", str(tmp_path / "mujoco"), "--quiet")
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "mujoco" / "metrics.json").read_text())[
        "termination"] == "completed"
    # it says, once, which plug-ins were left out and why
    warnings = [x for x in out.stderr.splitlines() if "warning" in x]
    assert warnings == [
        "drift-testbed: warning: controller plug-in 'broken-ctl' (broken_plugin:CONTROLLER, "
        f"from broken-plugin) failed to load: {BROKEN_ERROR}; it is left out",
        "drift-testbed: warning: plant plug-in 'broken-car' (broken_plugin:SPEC, from "
        f"broken-plugin) failed to load: {BROKEN_ERROR}; it is left out"]
    out = cli(broken_env, "run", "straight-full-throttle", "--plant", "toy-bicycle", "--set",
              "duration_s=1.0", "--no-plots", "--out", str(tmp_path / "toy"), "--quiet")
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("option, name", [("--plant", "broken-car"),
                                          ("--controller", "broken-ctl")])
def test_selecting_a_broken_plug_in_is_one_line_and_exit_2(broken_env, tmp_path, option,
                                                           name):
    out = cli(broken_env, "run", "straight-full-throttle", option, name, "--out",
              str(tmp_path / "run"), "--quiet")
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1, out.stderr
    assert f"plug-in {name!r} (broken_plugin:" in out.stderr and BROKEN_ERROR in out.stderr
    assert not (tmp_path / "run").exists()


# --- the project's tests do not depend on what else is installed --------------------------

# the modules whose cases loop over plants
PLANT_LOOPING_TESTS = ["tests/test_plant_contract.py", "tests/test_robustness.py",
                       "tests/test_input_scenarios.py", "tests/test_registry.py",
                       "tests/test_friction_step.py"]


def _collected(env) -> list[str]:
    # -n 0: collected in this process (the suite's addopts would start workers)
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-n", "0",
                          "-p", "no:cacheprovider", *PLANT_LOOPING_TESTS], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return [x for x in out.stdout.splitlines() if "::" in x]


@pytest.mark.slow
def test_the_suite_collects_the_same_cases_with_an_outside_plant_installed(plugin_env):
    without = dict(plugin_env, PYTHONPATH=os.environ.get("PYTHONPATH", ""))
    collected_without = _collected(without)
    assert _collected(plugin_env) == collected_without
    # the opt-in variable adds the installed plant to the loops over registered plants
    opted_in = _collected(dict(plugin_env, DRIFT_TESTBED_TEST_PLUGINS="1"))
    assert not any("toy-bicycle" in x for x in collected_without if "test_robustness" in x)
    assert any("toy-bicycle" in x for x in opted_in if "test_robustness" in x)
    assert any("plant[toy-bicycle]" in x for x in opted_in if "test_input_scenarios" in x)
