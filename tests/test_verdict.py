"""The one verdict (drift_testbed.tasks): its measures, its criteria, scenario thresholds, and
that every reader of a run (matrix, sweep, population) gives the same answer."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.supervisor import SupervisorSettings
from drift_testbed import cli
from drift_testbed.events import Termination
from drift_testbed.experiments.matrix import cell_of
from drift_testbed.scenario import DriverTable, load
from drift_testbed.sim.loop import LOOP_COLUMNS, LoopResult
from drift_testbed.sim.recorder import Recorder
from drift_testbed.sweep.execute import execute_run
from drift_testbed.tasks import DRIFT, QUIET, Criterion, DriftThresholds
from drift_testbed.tasks import metrics as m
from drift_testbed.tasks.registry import get_task_spec

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"


# --- measures ------------------------------------------------------------------------------

def test_spread_is_the_5_to_95_percent_band_and_ignores_one_spike():
    x = np.linspace(0.0, 100.0, 1001)
    assert m.spread(x) == pytest.approx(90.0, rel=1e-3)
    steady = np.full(500, 40.0)
    steady[250] = 100.0  # one sample's spike is not unsteady driving
    assert m.spread(steady) == pytest.approx(0.0)
    assert m.spread([np.nan]) is None


def test_dominant_period_of_a_limit_cycle_and_none_for_a_trend_or_noise():
    t = np.arange(0.0, 8.0, 0.01)
    cycle = 40 + 25 * np.sin(2 * np.pi * t / 1.6)
    assert m.dominant_period(t, cycle) == pytest.approx(1.6, rel=0.02)
    # a slow trim change is not an oscillation
    assert m.dominant_period(t, 40 + 2 * t) is None
    noise = np.random.default_rng(0).normal(size=t.size)
    assert m.dominant_period(t, noise) is None
    # a period the window cannot hold 1.5 times is not claimed
    assert m.dominant_period(t, np.sin(2 * np.pi * t / 7.0)) is None


def test_request_spans_start_once_the_pedal_is_floored():
    drv = DriverTable(steer_time_s=(0.0, 2.0, 4.0, 5.0, 15.0, 16.0),
                      steer_wheel_rad=(0.0, 1.0, 1.0, 1.5, 1.5, 0.0),
                      throttle_time_s=(0.0, 4.99, 5.0), throttle_pct=(20.0, 20.0, 100.0))
    # 2-4 s is a steady corner before the pedal is floored: not a drift request
    assert m.request_spans(drv, 0.05, 100.0, 20.0) == [(5.0, 15.0)]
    assert m.scored_windows([(5.0, 15.0)], 12.0) == [[7.0, 12.0]]  # a run cut at 12 s
    assert m.scored_windows([(5.0, 6.5)], 20.0) == []  # shorter than the settling
    given = dataclasses.replace(drv, hold_windows_s=((3.0, 9.0),))
    assert m.request_spans(given, 0.05, 100.0, 20.0) == [(3.0, 9.0)]


def test_initiation_and_responses_measure_yaw_peak_overshoot_and_settling():
    t = np.arange(0.0, 25.0, 0.01)
    # a request of -0.3 rad from 5 s, then -0.2 rad from 15 s
    req = np.where(t >= 15.0, -0.2, np.where(t >= 5.0, -0.3, 0.0))
    # beta swings to -0.4 at 6 s, settles on -0.3 from 7.5 s; after the change it swings
    # to -0.17 (0.03 past the new request, towards less sideslip), back at 16 s
    beta = np.where(t < 5, 0.0, np.where(t < 6, -0.4 * (t - 5), np.where(
        t < 7.5, -0.4 + 0.1 * (t - 6) / 1.5, -0.3)))
    beta = np.where(t >= 15.0, np.where(t < 16.0, -0.17, -0.2), beta)
    r = np.where(t < 5, 0.2, np.where(t < 6.5, 1.2, 0.6))
    init = m.initiation(t, r, 5.0, [[7.0, 15.0]])
    assert init["yaw_rate_peak_radps"] == pytest.approx(1.2)
    assert init["yaw_rate_steady_radps"] == pytest.approx(0.6)
    assert init["yaw_rate_overshoot_ratio"] == pytest.approx(2.0)
    spans = [(5.0, 15.0), (15.0, 25.0)]
    first, second = m.responses(t, beta, req, spans, m.scored_windows(spans, 25.0), 5.0, 0.05)
    assert first["request_rad"] == pytest.approx(-0.3)
    assert first["sideslip_overshoot_rad"] == pytest.approx(0.1, abs=1e-3)
    # inside |beta - req| <= 0.05 from beta = -0.35, i.e. 6.75 s: 1.75 s after activation
    assert first["settling_time_s"] == pytest.approx(1.75, abs=0.02)
    assert second["sideslip_overshoot_rad"] == pytest.approx(0.03, abs=1e-3)
    assert second["settling_time_s"] == pytest.approx(0.0)
    # a car still off the request at the end of its window never settled
    off = m.response(t, beta + np.where(t > 14, 0.2, 0.0), req, 5.0, [7.0, 15.0], 0.0, 0.05)
    assert off["settling_time_s"] is None


def test_recovered_at_is_the_supervisors_test_on_beta():
    sup = SupervisorSettings()
    t = np.arange(0.0, 10.0, 0.01)
    beta = np.where(t < 4, 0.3, 0.0)
    v = np.full_like(t, 15.0)
    at = m.recovered_at(t, beta, v, 3.0, sup, 0.01, 3.0)
    assert 5.0 < at < 5.6  # filter (0.2 s) + dwell (1 s) after 4 s
    assert m.recovered_at(t, beta, v, 9.5, sup, 0.01, 3.0) is None  # too little time left
    assert m.recovered_at(t, beta, np.zeros_like(t), 3.0, sup, 0.01, 3.0) is None  # standing


# --- criteria ------------------------------------------------------------------------------

def test_a_criterion_without_a_value_fails_with_its_reason():
    c = Criterion.check("hold_sideslip_rms_error_rad", None, "<=", 0.05, "rad", "no hold")
    assert not c.passed and c.text == "no hold"
    assert Criterion.check("x", 0.05, "<=", 0.05, "rad").passed
    assert not Criterion.check("x", float("nan"), "<=", 0.05, "rad").passed


def _synthetic_run(sc, *, throttle_cycle_pct=0.0, spin=False, handed_back=True):
    """A drift run's loop result on sc's timeline: activation at 5 s, the request held,
    an optional throttle limit cycle in the holds, hand-back 1 s after the wheel centres."""
    t = np.arange(0.0, sc.duration_s, 0.01)
    delta_d = np.array([sc.driver.steer(x) for x in t])
    req = sc.supervisor.sideslip_gain * delta_d
    mode = np.where((t >= 5.0) & (t < 33.9), 1.0, 0.0)
    if handed_back:
        mode = np.where((t >= 33.9) & (t < 34.9), 2.0, mode)
    beta = np.where(mode > 0, req, 0.0)
    throttle = np.where(mode > 0, 40.0 + throttle_cycle_pct * np.sin(2 * np.pi * t / 1.6), 20)
    cols = LOOP_COLUMNS + ["mode"]
    rec = Recorder(cols, t.size)
    for k in range(t.size):
        rec.append({"time_s": t[k], "speed_mps": 17.0, "sideslip_rad": beta[k],
                    "yaw_rate_radps": 0.55 if mode[k] else 0.1, "speed_ref_mps": 17.0,
                    "sideslip_ref_rad": beta[k], "driver_steer_rad": delta_d[k],
                    "driver_throttle_pct": sc.driver.throttle(t[k]),
                    "applied_steer_rad": -3.0 if mode[k] else delta_d[k],
                    "applied_throttle_pct": throttle[k], "active": float(mode[k] > 0),
                    "true_speed_mps": 17.0,
                    "true_sideslip_rad": -1.2 if spin and t[k] > 20 else beta[k],
                    "mode": mode[k]})
    term = Termination.SPUN_OUT if spin else Termination.COMPLETED
    return LoopResult(rec, [], term, 1.0, None, "synthetic")


@pytest.fixture(scope="module")
def paper_drift():
    return load("paper-drift")


def test_a_steady_held_drift_passes_every_criterion(paper_drift):
    metrics = paper_drift.task.score(paper_drift, _synthetic_run(paper_drift))
    verdict = metrics["verdict"]
    assert verdict["task"] == "drift-v1" and verdict["passed"], verdict["reason"]
    names = {c["name"] for c in verdict["criteria"]}
    assert {"ran_to_end", "max_abs_sideslip_rad", "activation_delay_s",
            "hold_sideslip_rms_error_rad", "throttle_spread_pct", "steer_spread_rad",
            "sideslip_overshoot_rad", "settling_time_s", "yaw_rate_overshoot_ratio",
            "recovery_time_s"} <= names


def test_a_throttle_limit_cycle_fails_steadiness_alone(paper_drift):
    # +/- 25 % about 40 %: a 5-95 % spread of about 49 %, the CommonRoad cycle's size
    metrics = paper_drift.task.score(paper_drift,
                                     _synthetic_run(paper_drift, throttle_cycle_pct=25.0))
    assert metrics["verdict"]["failed"] == ["throttle_spread_pct"]
    periods = [w["throttle_period_s"] for w in metrics["steadiness"]["windows"]
               if w["end_s"] - w["start_s"] > 4]
    assert periods and all(p == pytest.approx(1.6, rel=0.05) for p in periods)


def test_a_spin_and_a_missing_hand_back_fail_with_their_reasons(paper_drift):
    spun = paper_drift.task.score(paper_drift, _synthetic_run(paper_drift, spin=True))
    assert "max_abs_sideslip_rad" in spun["verdict"]["failed"]
    assert "spun out" in spun["verdict"]["reason"]
    kept = paper_drift.task.score(paper_drift, _synthetic_run(paper_drift, handed_back=False))
    assert kept["verdict"]["failed"] == ["recovery_time_s"]
    assert "not handed back" in kept["verdict"]["reason"]


def test_the_driver_alone_is_judged_without_assistance_criteria(paper_drift):
    sc = dataclasses.replace(paper_drift, controller="driver")
    metrics = sc.task.score(sc, _synthetic_run(sc))
    names = {c["name"] for c in metrics["verdict"]["criteria"]}
    assert "activation_delay_s" not in names and "hold_sideslip_rms_error_rad" in names


def test_quiet_task_fails_on_any_activation(paper_drift):
    quiet = load("straight-full-throttle")
    assert quiet.task.id == "quiet-v1"
    metrics = quiet.task.score(paper_drift, _synthetic_run(paper_drift))
    assert metrics["verdict"]["failed"] == ["activations"]
    assert "activated at 5.00 s" in metrics["verdict"]["reason"]


# --- scenario thresholds -------------------------------------------------------------------

def test_a_scenario_declares_its_own_thresholds_and_the_verdict_says_so(paper_drift):
    own = load("paper-drift", ["task.throttle_spread_max_pct=60.0"])
    assert own.task.thresholds.throttle_spread_max_pct == 60.0
    assert own.task.thresholds_changed == ("throttle_spread_max_pct",)
    run = _synthetic_run(paper_drift, throttle_cycle_pct=25.0)
    verdict = own.task.score(own, run)["verdict"]
    assert verdict["passed"] and verdict["thresholds_changed"] == ["throttle_spread_max_pct"]
    assert paper_drift.task.thresholds_changed == ()


@pytest.mark.parametrize("override, message", [
    ("task.hold_sideslip_rms_max_rad=-1.0", "task.hold_sideslip_rms_max_rad: must be in"),
    ("task.holdd=1", "task.holdd: unknown key"),
    ("task.name='nosuch'", "task.name: unknown task 'nosuch'"),
    ("task.name='convergence'", "task.name: task 'convergence' judges kind 'convergence'"),
])
def test_bad_task_settings_are_one_line_naming_the_field(override, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        load("paper-drift", [override])


def test_versioned_ids_carry_their_defaults():
    assert DRIFT.id == "drift-v1" and QUIET.id == "quiet-v1"
    assert get_task_spec("drift").build().thresholds == DriftThresholds()


# --- one verdict everywhere ----------------------------------------------------------------

@pytest.mark.slow
def test_run_matrix_sweep_and_population_read_the_same_verdict(tmp_path):
    """One short run: what `run` wrote, the matrix's cell, the sweep's success and the
    population's assisted arm all agree with the verdict in metrics.json."""
    out = tmp_path / "run"
    assert cli.main(["run", str(SHORT), "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    verdict = metrics["verdict"]
    assert cell_of("short", "mujoco", metrics).passed is verdict["passed"]
    res = execute_run({"run_id": "x", "scenario_text": SHORT.read_text(),
                       "scenario_source": str(SHORT), "overrides": [], "plots": False,
                       "record": False, "keep": ["metrics.json"]})
    assert res["success"] is verdict["passed"]
    assert res["failure_reason"] == verdict["reason"]
    swept = json.loads(res["files"]["metrics.json"])["verdict"]
    assert swept["criteria"] == verdict["criteria"]


# --- bad input to score and --oracle -------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--controller", "nosuch"], "--controller: unknown controller 'nosuch'"),
    (["--plants", "mujoco,nosuch"], "--plants: unknown plant 'nosuch'"),
    (["--plants", "mujoco,,single-track"], "--plants: empty list or empty item"),
    (["--plants", "mujoco,mujoco"], "--plants: mujoco given more than once"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclude each other"),
    (["--samples", "-1"], "--samples"),
    (["--set", "nmpc.horizon_steps=0"], "nmpc.horizon_steps"),
])
def test_bad_score_input_is_one_line_and_exit_2_before_any_run(args, message, capsys,
                                                               tmp_path):
    try:
        code = cli.main(["score", "--quick", "--out", str(tmp_path / "s"), *args])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "s" / "runs").exists() or not any((tmp_path / "s" / "runs").iterdir())


def test_sweep_oracle_with_a_bad_vary_is_one_line_and_exit_2(capsys, tmp_path):
    code = cli.main(["sweep", "paper-drift", "--oracle", "--vary", "friction=0.7..x",
                     "--samples", "2", "--out", str(tmp_path / "s")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "--vary" in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_an_interrupted_score_resumes_without_redoing_finished_runs(tmp_path, capsys):
    """The quick suite on the single-track plant, stopped after its first runs, then run
    again: the second call reuses what the first stored, and a third reuses everything and
    gives the same scorecard. What is tested is the counting, so every run is cut to 6 s
    (no drift: every cell still gets its verdict) with the friction drop moved to 5.5 s,
    inside the run (a step after the end is refused)."""
    args = ["score", "--quick", "--plants", "single-track", "--samples", "1", "--drivers", "1",
            "--set", "duration_s=6.0", "--set", "plant.friction_step_time_s=5.5",
            "--workers", "1", "--quiet", "--out", str(tmp_path / "s")]
    import drift_testbed.experiments.scorecard as scorecard

    real = scorecard.execute_tasks

    def first_three(tasks, *a, **kw):  # the first call stores three runs, then "Ctrl-C"
        lost, _ = real(tasks[:3], *a, **kw)
        return lost, True

    scorecard.execute_tasks = first_three
    try:
        assert cli.main(args) == 130
    finally:
        scorecard.execute_tasks = real
    capsys.readouterr()
    # the interrupted card counts only what finished, says so, and calls no unrun cell an error
    partial = json.loads((tmp_path / "s" / "scorecard.json").read_text())
    assert partial["interrupted"] and partial["runs"]["finished"] == 3
    assert partial["verdict_counts"]["single-track"]["runs"] == 3
    assert "Interrupted**: 3 of 10 planned runs" in (tmp_path / "s" / "scorecard.md").read_text()
    cells = partial["studies"]["matrix"]["single-track"]["cells"]
    assert not any("error" in c["failed"] for c in cells)
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "10 runs (3 reused)" in out
    card = json.loads((tmp_path / "s" / "scorecard.json").read_text())
    assert card["verdict_counts"]["single-track"]["runs"] == 4 + 1 + 2 + 1 + 1
    assert cli.main(args) == 0
    assert "10 runs (10 reused)" in capsys.readouterr().out
    again = json.loads((tmp_path / "s" / "scorecard.json").read_text())
    assert again["verdict_counts"] == card["verdict_counts"]


def test_the_scorecard_says_what_share_of_the_oracles_draws_the_controller_holds():
    from drift_testbed.experiments.scorecard import markdown

    mc = {"passed": 20, "runs": 60, "attribution": {"mismatch": 3, "structural": 37}}
    none_held = {"passed": 0, "runs": 60, "attribution": {"mismatch": 0, "structural": 60}}
    card = {"plants": ["mujoco", "commonroad"], "controller": "assisted", "suite": "full",
            "tasks": ["drift-v1"], "suite_definition": {"low_friction_scale": 0.5},
            "studies": {"monte_carlo": {"mujoco": mc, "commonroad": none_held}},
            "verdict_counts": {}}
    row = next(line for line in markdown(card).splitlines() if line.startswith("| Monte"))
    # 20 passed, 3 more that only the oracle passed: 20 of 23
    assert "20/60 (3 mismatch, 37 structural; 20 of the 23 held with the oracle)" in row
    assert "0/60 (0 mismatch, 60 structural)" in row  # nothing to take a share of
