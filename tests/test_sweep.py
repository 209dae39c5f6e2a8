"""drift-testbed sweep: --vary parsing, run planning, success rule, resume, results.csv."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from controller.errors import ConfigError
from drift_testbed import cli
from drift_testbed.plants import get_plant_spec, perturbations
from drift_testbed.sweep.plan import Vary, parse_vary, plan_runs
from drift_testbed.sweep.store import METRIC_COLUMNS, results_columns

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"


# --- parsing -------------------------------------------------------------------------------

def test_grid_start_stop_count_is_linspace_with_clean_values():
    v = parse_vary("plant.friction_scale=0.6:1.1:6")
    assert (v.name, v.kind) == ("plant.friction_scale", "grid")
    assert v.values == (0.6, 0.7, 0.8, 0.9, 1.0, 1.1)  # rounded: no 0.7000000000000001


def test_comma_list_keeps_values_and_types():
    assert parse_vary("plant.mass_scale=0.9,1.0,1.2").values == (0.9, 1.0, 1.2)
    assert parse_vary("nmpc.horizon_steps=40,60").values == (40, 60)
    assert parse_vary("friction=0.8").values == (0.8,)


def test_range_and_bare_name_are_monte_carlo_ranges():
    v = parse_vary("friction=0.7..1.0")
    assert (v.kind, v.low, v.high) == ("range", 0.7, 1.0)
    p = perturbations.get("latency_s")
    v = parse_vary("latency_s")
    assert (v.kind, v.low, v.high) == ("range", *p.default_range)
    assert parse_vary("all").kind == "all"


@pytest.mark.parametrize("text, message", [
    ("friction=1.0..0.7", "lo <= hi"),
    ("friction=0.6:1.1", "start:stop:count"),
    ("friction=0.6:1.1:0", "count must be an integer in"),
    ("friction=0.6:1.1:2.5", "count must be an integer in"),
    ("friction=abc", "not a number"),
    ("friction=", "no values"),
    ("grip=0.8,0.9", "unknown perturbation 'grip'"),
    ("grip", "unknown perturbation 'grip'"),
])
def test_bad_vary_is_a_config_error(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_vary(text)


# --- planning ------------------------------------------------------------------------------

def _plan(varies, samples=None, seed=None, plant="mujoco"):
    return plan_runs("name = 'x'", get_plant_spec(plant), [parse_vary(v) for v in varies], [],
                     samples, seed, scenario_seed=7)


def test_grid_is_the_cartesian_product_first_vary_slowest_with_one_seed():
    plans = _plan(["friction=0.6:1.1:6", "plant.mass_scale=0.9,1.0,1.2"])
    assert len(plans) == 18
    assert [p.params for p in plans[:4]] == [
        {"friction": 0.6, "plant.mass_scale": 0.9}, {"friction": 0.6, "plant.mass_scale": 1.0},
        {"friction": 0.6, "plant.mass_scale": 1.2}, {"friction": 0.7, "plant.mass_scale": 0.9}]
    assert {p.seed for p in plans} == {7}  # the scenario's seed: common random numbers
    assert "plant.friction_scale=0.6" in plans[0].overrides
    assert "plant.mass_scale=0.9" in plans[0].overrides
    assert plans[0].overrides[-1] == "seed=7"
    assert len({p.run_id for p in plans}) == 18
    assert {p.seed for p in _plan(["friction=0.8,1.0"], seed=3)} == {3}


def test_run_ids_change_with_the_code(monkeypatch):
    # resuming a sweep after the code, a model or a solver changed must recompute
    from drift_testbed.sweep import plan

    before = [p.run_id for p in _plan(["friction=0.8,1.0"])]
    monkeypatch.setattr(plan, "code_fingerprint", lambda: "another-build")
    after = [p.run_id for p in _plan(["friction=0.8,1.0"])]
    assert len(set(before) & set(after)) == 0
    assert [r[:5] for r in before] == [r[:5] for r in after]  # same index prefix


def test_monte_carlo_is_seeded_in_range_and_prefix_stable():
    a = _plan(["friction=0.7..1.1", "mass=0.9,1.2"], samples=20, seed=5)
    b = _plan(["friction=0.7..1.1", "mass=0.9,1.2"], samples=20, seed=5)
    assert [p.params for p in a] == [p.params for p in b]
    assert [p.run_id for p in a] == [p.run_id for p in b]
    assert all(0.7 <= p.params["friction"] <= 1.1 for p in a)
    assert {p.params["mass"] for p in a} == {0.9, 1.2}
    assert len({p.seed for p in a}) == 20  # every draw has its own noise seed
    # draw i does not depend on N, so a larger sweep extends (and resumes) a smaller one
    longer = _plan(["friction=0.7..1.1", "mass=0.9,1.2"], samples=30, seed=5)
    assert [p.run_id for p in longer[:20]] == [p.run_id for p in a]
    other = _plan(["friction=0.7..1.1", "mass=0.9,1.2"], samples=20, seed=6)
    assert [p.params for p in other] != [p.params for p in a]


def test_all_expands_to_the_plant_s_perturbations():
    mj = _plan(["all"], samples=1)[0].params
    st = _plan(["all"], samples=1, plant="single-track")[0].params
    assert set(mj) == {p.name for p in perturbations.for_plant(get_plant_spec("mujoco"))}
    assert "steering_delay_s" in mj and "steering_delay_s" not in st
    assert "payload_kg" not in mj  # it duplicates mass
    with pytest.raises(ConfigError, match="more than once"):
        _plan(["all", "friction"], samples=1)


def test_ranges_need_samples_and_samples_need_a_vary():
    with pytest.raises(ConfigError, match="needs --samples"):
        _plan(["friction=0.7..1.1"])
    with pytest.raises(ConfigError, match="at least one --vary"):
        _plan([], samples=3)


# --- command line --------------------------------------------------------------------------

def test_invalid_vary_key_is_one_line_and_exit_2(tmp_path, capsys):
    rc = cli.main(["sweep", str(SHORT), "--vary", "plant.grip=0.8,1.0", "--out",
                   str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "plant.grip: unknown key" in err
    assert not (tmp_path / "s").exists()  # validated before any work
    rc = cli.main(["sweep", str(SHORT), "--vary", "friction=0.6..0.8", "--out",
                   str(tmp_path / "s")])
    assert rc == 2 and "needs --samples" in capsys.readouterr().err
    # a value the plant rejects is caught up front too, not in a worker
    rc = cli.main(["sweep", str(SHORT), "--vary", "friction=0.8,-1", "--out",
                   str(tmp_path / "s")])
    assert rc == 2 and "friction_scale" in capsys.readouterr().err


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_writes_runs_csv_summary_and_resume_skips_finished_runs(tmp_path, capsys):
    out = tmp_path / "sweep"
    # 4 s: past activation (3 s), enough to exercise the whole pipeline cheaply
    args = ["sweep", str(SHORT), "--set", "duration_s=4.0", "--vary", "friction=0.9,1.0",
            "--out", str(out), "--no-plots", "--workers", "2", "--quiet"]
    assert cli.main(args) == 0
    assert "2/2 runs (0 reused)" in capsys.readouterr().out
    rows = _read(out / "results.csv")
    assert list(rows[0]) == results_columns(["friction"])
    for col in ("spun_out", "sideslip_rms_error_rad", "speed_rms_error_mps",
                "hold_sideslip_rms_error_rad", "activated_at_s", "deactivated_at_s",
                "qp_failures", "activations", "max_abs_sideslip_rad", "real_time_factor",
                "success", "seed"):
        assert col in rows[0]
    assert set(METRIC_COLUMNS) <= set(rows[0])
    assert [r["friction"] for r in rows] == ["0.9", "1.0"]
    assert {r["seed"] for r in rows} == {"0"}
    for r in rows:
        assert r["activated_at_s"] == "3.0"
        # 4 s ends before the release: no handover, so no success (and it says why)
        assert r["success"] == "False" and r["failure_reason"]
        run = out / "runs" / r["run_id"]
        assert {"metrics.json", "timeseries.csv", "states.npz", "run.json"} <= {
            f.name for f in run.iterdir()}
        assert not list(run.glob("*.png"))  # --no-plots
        metrics = json.loads((run / "metrics.json").read_text())
        assert math.isclose(metrics["max_abs_sideslip_rad"], float(r["max_abs_sideslip_rad"]))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs_finished"] == 2 and summary["success_rate"] == 0.0
    assert len(summary["worst_runs"]) == 2
    crit = summary["criteria_pass_rate"]
    # each verdict criterion on its own: activated in time, but never handed back
    assert crit["activation_delay_s"] == 1.0 and crit["recovery_time_s"] == 0.0
    assert summary["task"] == "drift-v1" and summary["failed_criteria"]["recovery_time_s"] == 2
    assert (out / "errors.png").stat().st_size > 0 and (out / "success_map.png").exists()

    stamps = {r["run_id"]: (out / "runs" / r["run_id"] / "run.json").stat().st_mtime_ns
              for r in rows}
    assert cli.main(args) == 0
    assert "2/2 runs (2 reused)" in capsys.readouterr().out
    assert stamps == {i: (out / "runs" / i / "run.json").stat().st_mtime_ns for i in stamps}
    assert _read(out / "results.csv") == rows

    # a crash mid-write leaves only a hidden partial folder: that run is redone, the
    # other kept; the grid extended by one value reuses both earlier runs
    lost = rows[1]["run_id"]
    (out / "runs" / lost).rename(out / "runs" / f".{lost}.partial")
    args[5] = "friction=0.9,1.0,1.05"
    assert cli.main(args) == 0
    assert "3/3 runs (1 reused)" in capsys.readouterr().out
    again = _read(out / "results.csv")
    assert [r["run_id"] for r in again[:2]] == [r["run_id"] for r in rows]
    keep = ("run_id", "max_abs_sideslip_rad", "sideslip_rms_error_rad", "activated_at_s")
    assert [{k: r[k] for k in keep} for r in again[:2]] == [{k: r[k] for k in keep}
                                                            for r in rows]
    assert not (out / "runs" / f".{lost}.partial").exists()


def test_record_failures_keeps_a_recording_of_failed_runs_only(tmp_path, capsys):
    pytest.importorskip("rerun")
    out = tmp_path / "rec"
    # 3.5 s ends before the release, so the run fails ("no hold window scored")
    assert cli.main(["sweep", str(SHORT), "--set", "duration_s=3.5", "--vary", "friction=1.0",
                     "--record-failures", "--no-plots", "--quiet", "--out", str(out)]) == 0
    (row,) = _read(out / "results.csv")
    assert row["success"] == "False"
    rrd = out / "runs" / row["run_id"] / "failure.rrd"
    assert rrd.stat().st_size > 1000
    assert rrd.read_bytes()[:4] == b"RRF2"  # Rerun's file magic


def test_run_figures_only_with_plots(tmp_path, capsys):
    """Each run's figures cost about as much as a short run: a sweep draws them on
    request (--plots); by default, as with --no-plots, the runs have none."""
    base = ["sweep", str(SHORT), "--set", "duration_s=3.5", "--vary", "friction=1.0",
            "--workers", "1", "--quiet"]
    for flag, expect in (([], False), (["--plots"], True)):
        out = tmp_path / ("with" if expect else "without")
        assert cli.main([*base, *flag, "--out", str(out)]) == 0
        (run,) = (out / "runs").iterdir()
        assert bool(list(run.glob("time_history.png"))) is expect
    with pytest.raises(SystemExit) as exc:  # argparse: the two exclude each other
        cli.main([*base, "--plots", "--no-plots", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2
    capsys.readouterr()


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
