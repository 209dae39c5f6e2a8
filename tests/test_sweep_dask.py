"""The same sweep on local worker processes and on a Dask cluster gives the same rows.

The cluster is a real scheduler plus two worker processes on loopback
(distributed.LocalCluster), reached through `--scheduler tcp://127.0.0.1:PORT`
exactly as a remote one would be.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.sweep.store import DETERMINISTIC_COLUMNS

distributed = pytest.importorskip("distributed", reason="needs the [cluster] extra")

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"
# Monte-Carlo with measurement noise, so the per-run seeds matter for the comparison.
SWEEP = ["--set", "duration_s=4.0", "--samples", "2", "--seed", "3",
         "--vary", "friction=0.85..1.0", "--vary", "noise_sideslip_rad=0.002..0.005",
         "--no-plots", "--quiet"]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def cluster():
    # dashboard_address=":0": the HTTP server on a free port (None means 8787, which two
    # clusters started at once, e.g. on two xdist workers, fight over: a warning, an error
    # here).
    with distributed.LocalCluster(host="127.0.0.1", processes=True, n_workers=2,
                                  threads_per_worker=1, dashboard_address=":0",
                                  scheduler_port=0) as lc:
        yield lc.scheduler_address


def test_dask_sweep_matches_local_sweep(tmp_path, cluster, capsys):
    assert cluster.startswith("tcp://127.0.0.1:")
    assert cli.main(["sweep", str(SHORT), *SWEEP, "--workers", "2",
                     "--out", str(tmp_path / "local")]) == 0
    capsys.readouterr()
    assert cli.main(["sweep", str(SHORT), *SWEEP, "--scheduler", cluster,
                     "--out", str(tmp_path / "dask")]) == 0
    assert "2/2 runs (0 reused)" in capsys.readouterr().out
    local, remote = _rows(tmp_path / "local/results.csv"), _rows(tmp_path / "dask/results.csv")
    assert len(local) == 2
    cols = [*DETERMINISTIC_COLUMNS, "friction", "noise_sideslip_rad"]
    assert [{c: r[c] for c in cols} for r in remote] == [{c: r[c] for c in cols} for r in local]
    assert local[0]["seed"] != local[1]["seed"]
    # the time series agree sample for sample, not only the summary metrics
    for r in local:
        a = (tmp_path / "local/runs" / r["run_id"] / "timeseries.csv").read_text()
        b = (tmp_path / "dask/runs" / r["run_id"] / "timeseries.csv").read_text()
        assert _drop_timing(a) == _drop_timing(b)


def _drop_timing(text: str) -> list[list[str]]:
    """timeseries.csv without the wall-clock columns (solve times differ run to run)."""
    rows = list(csv.reader(text.splitlines()))
    timing = {"solve_time_ms", "preparation_ms", "feedback_ms"}
    keep = [i for i, c in enumerate(rows[0]) if c not in timing]
    return [[r[i] for i in keep] for r in rows]


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    # port 9 (discard) on loopback: nothing listens there, the connection is refused
    rc = cli.main(["sweep", str(SHORT), "--vary", "friction=1.0", "--scheduler",
                   "tcp://127.0.0.1:9", "--out", str(tmp_path / "s"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot connect" in err and err.count("\n") == 1


def test_the_refusal_check_lets_a_listening_address_through():
    import socket

    import drift_testbed.sweep.execute as execute

    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        execute._refuse_if_nothing_listens(f"tcp://127.0.0.1:{port}")  # no error
        execute._refuse_if_nothing_listens(f"127.0.0.1:{port}")
    with pytest.raises(ConfigError, match="connection refused"):
        execute._refuse_if_nothing_listens(f"127.0.0.1:{port}")


def test_a_scheduler_without_workers_is_refused_not_waited_on(tmp_path, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import drift_testbed.sweep.execute as execute

    monkeypatch.setattr(execute, "WORKER_WAIT_S", 2.0)
    with distributed.LocalCluster(host="127.0.0.1", n_workers=0, processes=True,
                                  dashboard_address=":0", scheduler_port=0) as cluster:
        rc = cli.main(["sweep", str(DATA / "short-drift.toml"), "--vary", "friction=1.0",
                       "--scheduler", cluster.scheduler_address, "--out", str(tmp_path),
                       "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "no worker joined within 2 s" in err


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
