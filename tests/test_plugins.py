"""A plant from outside the package (tests/plugins/toy_plant, its own pyproject.toml) is
installed and used with no change to drift_testbed: listed, run on a scenario, swept on
local workers and on a Dask cluster.

It is installed with pip into a temporary folder put on PYTHONPATH of the commands and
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

PLUGIN = Path(__file__).parent / "plugins" / "toy_plant"
# paper-drift up to the end of its first hold: activation at 5 s, scored hold 7-12 s
SHORT = ["--set", "duration_s=12.0"]


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("plugin")
    src, site = root / "src", root / "site"
    shutil.copytree(PLUGIN, src)  # pip writes build files next to the sources
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(src)],
                   check=True, capture_output=True, text=True)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    return env


def cli(env, *args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drift_testbed.cli", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_outside_plant_is_registered_and_listed(plugin_env):
    out = cli(plugin_env, "list", "--plants")
    assert out.returncode == 0, out.stderr
    assert "toy-bicycle" in out.stdout and "example plug-in" in out.stdout


def test_outside_plant_keeps_the_plant_contract(plugin_env, tmp_path):
    """The contract checks, run the way a plug-in author runs them on their plant."""
    code = ("from drift_testbed.plants.contract import CHECKS\n"
            "from drift_testbed.plants.registry import get_plant_spec\n"
            "spec = get_plant_spec('toy-bicycle')\n"
            "for check in CHECKS:\n"
            "    check(spec)\n"
            "print('contract kept by', spec.name)\n")
    out = subprocess.run([sys.executable, "-c", code], env=plugin_env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "contract kept by toy-bicycle" in out.stdout


def test_paper_drift_runs_on_the_outside_plant(plugin_env, tmp_path):
    out = cli(plugin_env, "run", "paper-drift", "--plant", "toy-bicycle", *SHORT,
              "--out", str(tmp_path), "--quiet")
    assert out.returncode == 0, out.stderr
    # the MuJoCo-only field of paper-drift's [plant] is dropped, and the user is told
    assert "dropped [plant] fields it does not have: model" in out.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["plant"] == "toy-bicycle"  # labelled by the plant that ran
    assert m["termination"] == "completed" and m["activated_at_s"] == pytest.approx(5.0)
    assert not m["spun_out"]
    for name in ("timeseries.csv", "states.npz", "time_history.png"):
        assert (tmp_path / name).is_file()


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
                                  threads_per_worker=1, dashboard_address=None,
                                  scheduler_port=0) as lc:
        out = cli(plugin_env, "sweep", "paper-drift", "--plant", "toy-bicycle", *SHORT,
                  "--vary", "friction=0.95,1.0", "--scheduler", lc.scheduler_address,
                  "--no-plots", "--quiet", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    rows = _rows(tmp_path / "results.csv")
    assert len(rows) == 2 and all(r["error"] == "" for r in rows)
