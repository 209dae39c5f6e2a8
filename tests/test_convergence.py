"""Paper Sec. IV-A through the command line: every initial state converges within 10 s."""

import json

import pytest


@pytest.fixture(scope="module")
def run_dir(cached_run):
    # `drift-testbed run nominal-convergence`, in this process (cli.main): a fresh
    # interpreter added only its imports
    return cached_run("nominal-convergence")


def test_all_initial_conditions_converge_within_10_s(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert len(m["runs"]) >= 6
    for r in m["runs"]:
        assert r["converged"], r
        assert r["time_to_converge_s"] <= 10.0
        assert len(r["initial_state"]) == 5 and len(r["final_state"]) == 5
        assert abs(r["final_state"][0] - 20.0) <= 0.2
        assert abs(r["final_state"][1] + 0.43) <= 0.01
        assert abs(r["final_state"][2] - m["equilibrium"]["yaw_rate_radps"]) <= 0.01
    straight = m["runs"][0]["initial_state"]
    assert straight == [15.0, 0.0, 0.0, 0.0, 0.0]
    assert m["equilibrium"]["yaw_rate_radps"] == pytest.approx(0.4576, abs=5e-4)
    assert m["nmpc"]["qp_failures"] == 0


def test_outputs_written(run_dir):
    assert (run_dir / "convergence.png").stat().st_size > 10_000
    header = (run_dir / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["run", "time_s", "speed_mps", "sideslip_rad"]
