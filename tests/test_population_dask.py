"""A population on a Dask cluster gives the same drivers' results as on local workers."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from drift_testbed import cli

distributed = pytest.importorskip("distributed", reason="needs the [cluster] extra")

SHORT = Path(__file__).parent / "data" / "short-drift.toml"
ARGS = ["--drivers", "1", "--seed", "4", "--set", "duration_s=5.0", "--no-plots", "--quiet"]
# everything but wall-clock timing
COMPARED = ["driver", "plant_seed", "reaction_delay_s", "throttle_shift_s",
            "assisted_success", "assisted_failure_reason", "assisted_failed_criteria",
            "assisted_max_abs_sideslip_rad", "assisted_hold_sideslip_rms_error_rad",
            "unassisted_success", "unassisted_failure_reason", "unassisted_max_abs_sideslip_rad",
            "unassisted_termination"]


@pytest.fixture
def cluster():
    with distributed.LocalCluster(host="127.0.0.1", processes=True, n_workers=2,
                                  threads_per_worker=1, dashboard_address=":0",
                                  scheduler_port=0) as lc:
        yield lc.scheduler_address


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_dask_population_matches_local(tmp_path, cluster):
    assert cli.main(["population", str(SHORT), *ARGS, "--workers", "2",
                     "--out", str(tmp_path / "local")]) == 0
    assert cli.main(["population", str(SHORT), *ARGS, "--scheduler", cluster,
                     "--out", str(tmp_path / "dask")]) == 0
    local, remote = _rows(tmp_path / "local/results.csv"), _rows(tmp_path / "dask/results.csv")
    assert len(local) == len(remote) == 1
    assert [{c: r[c] for c in COMPARED} for r in remote] == [
        {c: r[c] for c in COMPARED} for r in local]
